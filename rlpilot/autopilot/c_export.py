"""The whole decision step as C: ``rlpilot export POLICY.safetensors --c DIR`` writes
``DIR/rlpilot_policy.h`` and ``DIR/rlpilot_policy.c``, dependency-free C99.

**What is in the C**: the observer of the policy's layout (the error integrals, the
disturbance observers of ``default_rel``/``default_dist`` and of ``long_rel``/``long_est``,
the nominal trim table of the longitudinal layouts), the actor (the policy file's float32
weights as ``static const double`` arrays), the output mapping, the action scaling
(deflection or rate) and the limits (saturation, then the rate limit from the previous
command; the throttle's too), all in double precision, transliterated operation for
operation from the Python flight computer (:class:`~rlpilot.autopilot.policy_file.PolicyController`,
:class:`~rlpilot.autopilot.policy_file.LongPolicyController`). No allocation, no I/O, nothing
of libc but ``<math.h>`` (``tanh``; ``fabs``, ``rint`` for the thrust observer's sin/cos,
which are Cephes' polynomials as the simulator's). The constants (scales, models, the
nominal aircraft's trim table for the default aircraft) are the Python objects' own values,
written as shortest round-trip decimals, so C reads the same doubles.

The API (one policy per pair of files; docs/c_export.md)::

    void rlpilot_reset(rlpilot_state *state, rlpilot_command initial);
    rlpilot_command rlpilot_step(rlpilot_state *state, const rlpilot_measurement *m,
                                 const rlpilot_goal *g);

In double precision it agrees with the Python flight computer evaluated in double (its
observation left in float64, the actor's forward pass in float64) to rounding; the Python
flight computer as flown casts the observation to float32 and runs the actor in float32, a
difference of about 1e-7 rad (tests/test_c_export.py measures both).

Supported: the pitch layouts ``seed``, ``seed_goal``, ``seed_qdot``, ``default``,
``default_dist``, ``default_rel`` and the longitudinal ``long_default``, ``long_rel``,
``long_est``; anything else is refused with one line.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from rlpilot import models
from rlpilot.autopilot import c_template as T

HEADER_NAME, SOURCE_NAME = "rlpilot_policy.h", "rlpilot_policy.c"
PITCH_LAYOUTS = ("seed", "seed_goal", "seed_qdot", "default", "default_dist", "default_rel")
LONG_LAYOUTS = ("long_default", "long_rel", "long_est")
SUPPORTED = PITCH_LAYOUTS + LONG_LAYOUTS
ACTIVATIONS = ("relu", "tanh", "none")
DEG = 180.0 / math.pi


class CExportError(ValueError):
    """A policy the C export cannot write; the message is one line."""


def lit(x: Any) -> str:
    """``x`` as a C double literal that reads back as the same double (negatives in parentheses)."""
    v = float(x)
    if not math.isfinite(v):
        raise CExportError(f"expected finite constants for C, got {v!r}")
    r = repr(v)
    if "e" not in r and "." not in r:
        r += ".0"
    return f"({r})" if v < 0 else r


def _array(values: np.ndarray, per_line: int = 6) -> str:
    flat = [lit(v).strip("()") for v in np.asarray(values, dtype=np.float64).ravel()]
    rows = [", ".join(flat[i:i + per_line]) for i in range(0, len(flat), per_line)]
    return "".join(f"    {r},\n" for r in rows)


def _rows(table: np.ndarray) -> str:
    return "".join("    {" + _array(row, len(row)).strip().rstrip(",") + "},\n" for row in table)


def check_supported(policy: Any) -> str:
    """The policy's model name if the C export supports its observer, action and actor
    (the elevator alone, or elevator and throttle with an airspeed goal);
    :class:`CExportError` (one line) otherwise."""
    from rlpilot.autopilot.layouts import flies_airspeed

    meta = policy.meta
    model = str(meta.get("model", models.DEFAULT))
    layout = meta.get("observation", {}).get("layout")
    if layout not in (LONG_LAYOUTS if flies_airspeed(models.get(model)) else PITCH_LAYOUTS):
        raise CExportError("expected a policy whose observation layout the C export supports "
                           f"({', '.join(SUPPORTED)}), "
                           f"got {model} layout {layout!r:.40}")
    mode = meta.get("action", {}).get("mode")
    if mode not in ("deflection", "rate"):
        raise CExportError(f"expected action mode deflection or rate for C, got {mode!r:.40}")
    bad = [a for a in policy.activations if a not in ACTIVATIONS]
    if bad or policy.output not in ("tanh", "clip"):
        raise CExportError(f"expected activations {'/'.join(ACTIVATIONS)} and output tanh or clip for C, got "
                           f"{'/'.join(policy.activations)} and {policy.output!r:.20}")
    return model


def _actor(policy: Any) -> dict[str, str]:
    """The MLP: each layer's weights stored transposed (``WT{i}[in][out]``), so that the inner
    loop runs over the outputs (independent sums, which the compiler may vectorise) while each
    output still sums its inputs in order, then adds its bias."""
    weights, layers = [], []
    n = len(policy.weights)
    width = max(int(w.shape[0]) for w, _ in policy.weights[:-1]) if n > 1 else 0
    bufs = ["h0", "h1"][:min(n - 1, 2)]
    src = "obs"
    for i, ((w, b), act) in enumerate(zip(policy.weights, policy.activations)):
        out_dim, in_dim = (int(d) for d in w.shape)
        weights.append(f"static const double WT{i}[{in_dim}][{out_dim}] = {{\n{_rows(np.asarray(w).T)}}};\n"
                       f"static const double B{i}[{out_dim}] = {{\n{_array(b)}}};\n")
        dst = "action" if i == n - 1 else bufs[i % 2]
        f = {"relu": "s < 0.0 ? 0.0 : s", "tanh": "tanh(s)", "none": "s"}[act]
        layers.append(T.LAYER.substitute(i=i, n_in=in_dim, n_out=out_dim, x=src, y=dst, f=f))
        src = dst
    d_out = int(policy.weights[-1][0].shape[0])
    fn = "tanh(action[i])" if policy.output == "tanh" else "clipd(action[i], -1.0, 1.0)"
    layers.append(f"    for (i = 0; i < {d_out}; ++i)\n        action[i] = {fn};\n")
    buffers = "".join(f"    double {b}[{width}];\n" for b in bufs)
    return {"weights": "".join(weights), "layers": "".join(layers), "buffers": buffers + "    int i, j;\n"}


def _pitch_observer(policy: Any, dt: float) -> str:
    spec = policy.obs_spec
    common = {"int_band": lit(spec.int_band_deg), "int_max": lit(spec.int_max_deg_s)}
    parts = []
    layout = spec.layout
    if layout in PITCH_LAYOUTS[:3]:
        body = T.PITCH_BODY[layout]
    else:
        dist, u, extra = "", "cmd_prev", ""
        if layout != "default":
            k, cm0, cm_a, cm_q, cm_de, beta, g = _dist_const(spec, dt)
            rel = layout == "default_rel"
            parts.append(T.TRIM_PITCH.substitute(cm0=lit(cm0), cm_alpha=lit(cm_a), cm_de=lit(cm_de)) if rel else "")
            parts.append(T.DIST_PITCH.substitute(
                fresh_dist="        s->dist = nominal_trim(theta) - cmd_prev;\n" if rel else "",
                g=lit(g), k=lit(k), cm0=lit(cm0), cm_a=lit(cm_a), cm_q=lit(cm_q), cm_de=lit(cm_de), beta=lit(beta)))
            dist = "    update_dist(s, theta, q, cmd_prev);\n    s->q_prev = q; s->theta_prev = theta;\n"
            if rel:
                u = "(cmd_prev + s->dist - nominal_trim(theta))"
            else:
                extra = (f"    obs[5] = clipd(s->dist * DEG / {lit(spec.dist_scale_deg)}, -{lit(spec.clip)}, "
                         f"{lit(spec.clip)});\n")
        body = T.PITCH_DEFAULT.substitute(
            dist=dist, u=u, extra=extra, err_scale=lit(spec.err_scale_deg), clip=lit(spec.clip),
            q_scale=lit(spec.q_scale_deg_s), cmd_scale=lit(spec.cmd_scale_deg), goal_scale=lit(spec.goal_scale_deg),
            **common)
    parts.append(T.OBSERVE_PITCH.substitute(body=body, **common))
    return "".join(parts)


def _dist_const(spec: Any, dt: float) -> tuple[float, ...]:
    """The pitch disturbance observer's constants (k, cm0, cm_a, cm_q, cm_de, beta, g), as the
    Python observer derives them (observation.py's ``Observer``)."""
    tau, lag = spec.dist_tau_s, spec.dist_lag_s
    return (*spec.model, dt / (tau + dt), 1.0 - math.exp(-0.5 * dt / lag) if lag > 0 else 1.0)


def _long_observer(policy: Any, dt: float) -> str:
    from rlpilot.autopilot.policy_file import long_obs_spec
    from rlpilot.autopilot.trim_table import trim_table
    from rlpilot.autopilot.observation import LongObserver
    from rlpilot.sim.longitudinal.kernel import CEPHES

    spec = long_obs_spec(policy)
    trim = trim_table()
    obs = LongObserver(spec, trim, dt)
    parts = [T.TRIM_TABLE.substitute(
        nv=trim.nv, nt=trim.nt, v0=lit(trim.v0), dv=lit(trim.dv), t0=lit(trim.t0), dth=lit(trim.dth),
        fv_max=lit(trim.nv - 1.000001), ft_max=lit(trim.nt - 1.000001),
        elevator=_rows(trim.table[0]), throttle=_rows(trim.table[1]))]
    rel, thr = "pe - de_trim", "pt"
    if obs.moment is not None:
        pc, cm0, cm_a, cm_qc, cm_de = obs.moment.model
        parts.append(T.MOMENT.substitute(pc=lit(pc), cm0=lit(cm0), cm_a=lit(cm_a), cm_qc=lit(cm_qc), cm_de=lit(cm_de),
                                         beta=lit(obs.moment.beta)))
        rel = "moment_update(s, q, v, alpha, pe)"
    if obs.thrust is not None:
        c = CEPHES
        parts.append(T.SINCOS.substitute(
            **{f"s{i}": lit(x) for i, x in enumerate(c["sin"])}, **{f"c{i}": lit(x) for i, x in enumerate(c["cos"])},
            pio4=lit(c["pi_4"]), two_over_pi=lit(2.0 / math.pi), dp1=lit(2 * c["pi_4_parts"][0]),
            dp2=lit(2 * c["pi_4_parts"][1]), dp3=lit(2 * c["pi_4_parts"][2])))
        th = obs.thrust
        rs, m, g, cl0, cl_a, cl_qc, cl_de, cd0, cd_a, k, cd_de, power, vmin = th.model[:13]
        parts.append(T.THRUST.substitute(
            rs=lit(rs), m=lit(m), g=lit(g), cl0=lit(cl0), cl_a=lit(cl_a), cl_qc=lit(cl_qc), cl_de=lit(cl_de),
            cd0=lit(cd0), cd_a=lit(cd_a), k=lit(k), cd_de=lit(cd_de), power=lit(power), vmin=lit(vmin),
            lag_gain=lit(th.lag_gain), max_step=lit(th.max_step), beta=lit(th.beta)))
        thr = "thrust_update(s, theta, q, v, alpha, pe, pt)"
    parts.append(T.OBSERVE_LONG.substitute(
        int_band=lit(spec.int_band_deg), int_max=lit(spec.int_max_deg_s), v_int_band=lit(spec.v_int_band_m_s),
        v_int_max=lit(spec.v_int_max_m_s_s), rel=rel, thr=thr, err_scale=lit(spec.err_scale_deg), clip=lit(spec.clip),
        q_scale=lit(spec.q_scale_deg_s), v_err_scale=lit(spec.v_err_scale_m_s), cmd_scale=lit(spec.cmd_scale_deg),
        throttle_scale=lit(spec.throttle_scale), goal_scale=lit(spec.goal_scale_deg),
        v_goal_mid=lit(spec.v_goal_mid_m_s), v_goal_scale=lit(spec.v_goal_scale_m_s)))
    return "".join(parts)


def _state_fields(text: str) -> list[str]:
    names = []
    for line in text.splitlines():
        decl = line.split("/*")[0].strip().removeprefix("double").strip().rstrip(";")
        names += [n.strip() for n in decl.split(",") if n.strip()]
    return names


def _libm(policy: Any, layout: str) -> list[str]:
    """What of <math.h> the C uses."""
    used = ["isfinite"]
    if "tanh" in policy.activations or policy.output == "tanh":
        used.append("tanh")
    return used + (["fabs", "rint", "NAN"] if layout == "long_est" else [])


def c_sources(policy: Any, source: str = "policy") -> tuple[str, str]:
    """(header, source) of the C decision step for ``policy`` (a loaded
    :class:`~rlpilot.autopilot.policy_file.Policy`); ``source`` names it in the comments.
    :class:`CExportError` (one line) for a policy it does not support."""
    from rlpilot.autopilot.policy_file import long_limits

    from rlpilot.autopilot.layouts import flies_airspeed

    model = check_supported(policy)
    long = flies_airspeed(models.get(model))
    if long:
        elevator, throttle = long_limits(policy)
    else:
        elevator, throttle = policy.limits, None
    dt = float(elevator.dt_s)
    layout = policy.meta["observation"]["layout"]
    mode = policy.meta["action"]["mode"]
    n_obs, n_act = int(policy.weights[0][0].shape[1]), int(policy.weights[-1][0].shape[0])
    state = T.LONG_STATE if long else T.PITCH_STATE
    fill = {"source": source, "sha256": policy.sha256, "layout": layout, "model": model, "mode": mode, "dt": lit(dt)}
    header = T.HEADER.substitute(
        fill, layers="/".join(policy.activations) + f" {'x'.join(str(w.shape[0]) for w, _ in policy.weights)}",
        output=policy.output, libm=", ".join(_libm(policy, layout)),
        dt_ms=f"{dt * 1000:g}", n_obs=n_obs, n_act=n_act, meas_fields=T.LONG_MEAS if long else T.PITCH_MEAS,
        goal_fields=T.LONG_GOAL if long else T.PITCH_GOAL, cmd_fields=T.LONG_CMD if long else T.PITCH_CMD,
        state_fields=state)
    observer = _long_observer(policy, dt) if long else _pitch_observer(policy, dt)
    actor = _actor(policy)
    elev = "a * " + lit(elevator.limit_rad) if mode == "deflection" else "prev + a * " + lit(elevator.max_step_rad)
    thr_code, raw_thr, finite = "", "", "isfinite(action[0])"
    if long:
        span = throttle.high - throttle.low
        expr = (f"{lit(throttle.low)} + (a + 1.0) * 0.5 * {lit(span)}" if mode == "deflection"
                else f"prev + a * {lit(throttle.max_step)}")
        thr_code = T.THROTTLE.substitute(throttle=expr, low=lit(throttle.low), high=lit(throttle.high),
                                         max_step=lit(throttle.max_step))
        raw_thr = "        out.throttle = action[1];\n"
        finite += " && isfinite(action[1])"
    zero = "".join(f"    state->{f} = 0.0;\n" for f in _state_fields(state))
    source_text = (T.SOURCE_HEAD.substitute(fill, deg=lit(DEG)) + observer
                   + T.STEP.substitute(actor, zero=zero, finite=finite, raw_throttle=raw_thr, elevator=elev,
                                       limit=lit(elevator.limit_rad), max_step=lit(elevator.max_step_rad),
                                       throttle=thr_code))
    return header, source_text


def write_c(policy: Any, out_dir: str | Path, source: str = "policy") -> list[Path]:
    """Write :data:`HEADER_NAME` and :data:`SOURCE_NAME` for ``policy`` into ``out_dir``
    (made if missing); returns their paths. ValueError (one line) on any problem."""
    header, text = c_sources(policy, source)
    d = Path(out_dir)
    try:
        d.mkdir(parents=True, exist_ok=True)
        paths = [d / HEADER_NAME, d / SOURCE_NAME]
        for p, t in zip(paths, (header, text)):
            p.write_text(t, encoding="utf-8")
    except OSError as exc:
        raise CExportError(f"{d}: cannot write the C files ({exc.strerror or type(exc).__name__})") from None
    return paths


def export_c(src: str | Path, out_dir: str | Path, others: dict[str, Any] | None = None) -> str:
    """``rlpilot export POLICY.safetensors --c DIR``: returns the line to print; ValueError
    (one line) on any problem. ``others``: the export's other output flags (none may be given)."""
    from rlpilot.autopilot.policy_file import SUFFIX, load_policy

    given = {k: v for k, v in (others or {}).items() if v is not None}
    if given:
        flag, value = next(iter(given.items()))
        raise CExportError(f"expected --c alone, got --c and {flag} {value!r:.60}")
    p = Path(src)
    if p.suffix != SUFFIX:
        raise CExportError(f"expected a policy file ({SUFFIX}) to export --c, got {str(p)!r:.80}: export the "
                           f"checkpoint to a policy file first (--out NAME{SUFFIX})")
    pol = load_policy(p)
    paths = write_c(pol, out_dir, p.name)
    return (f"wrote {paths[0]} and {paths[1]}: the whole decision step of {p} ({pol.meta.get('model', 'pitch')}, "
            f"{pol.meta['observation']['layout']}, {pol.meta['action']['mode']}), double precision C99, "
            f"sha256 {pol.sha256[:12]}")
