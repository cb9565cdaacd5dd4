"""Configuration files and values that must not blow up ``rlpilot train``: a YAML alias
bomb, special files, values whose repr is huge, and hyper-parameters that cannot fit in
this machine's memory. Each one is a one-line error, through the real CLI, before any
training starts."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rlpilot.errors import bounded_repr
from rlpilot.rl.hyperparams import load_hyperparams
from rlpilot.rl.memory_check import check_memory, needed_bytes
from rlpilot.rl.task_options import parse_env_kwargs
from rlpilot.models.pitch.learning import TRAIN_PRESETS

ROOT = Path(__file__).resolve().parent.parent


def bomb(levels: int = 9) -> str:
    """The classic "billion laughs": 9 levels of 9 aliases, 9**9 strings once expanded."""
    names = "abcdefghi"[:levels]
    lines = [f'{names[0]}: &{names[0]} ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]']
    lines += [f"{c}: &{c} [{','.join([f'*{p}'] * 9)}]" for p, c in zip(names, names[1:])]
    return "\n".join(lines) + "\n"


def train_cli(*argv: str, timeout: float = 8.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "rlpilot", "train", *argv], capture_output=True, text=True,
                          cwd=ROOT, timeout=timeout)


def one_line(r: subprocess.CompletedProcess) -> str:
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1, (r.returncode, r.stderr[-2000:])
    assert "Traceback" not in r.stderr
    return lines[0]


# ------------------------------------------------------------------ 12a: the alias bomb
@pytest.mark.timeout(10)
def test_an_alias_bomb_in_hyperparams_is_refused_at_once(tmp_path):
    f = tmp_path / "bomb.yml"
    f.write_text(bomb() + "rlpilot/Pitch-v0:\n  env_kwargs: {goal_range_deg: *i}\n")
    assert len(f.read_bytes()) <= 410
    line = one_line(train_cli("--hyperparams", str(f), "--out", str(tmp_path / "x.safetensors"),
                              "--run-dir", str(tmp_path / "run")))
    assert "bomb.yml: expected YAML, got an alias *a (YAML aliases and anchors are not supported" in line
    assert not (tmp_path / "run").exists()  # no training started


@pytest.mark.timeout(10)
def test_an_alias_bomb_in_env_kwargs_is_refused_at_once(tmp_path):
    value = "[" + ", ".join(line.split(": ", 1)[1] for line in bomb().splitlines()) + "]"
    line = one_line(train_cli("--env-kwargs", f"goal_range_deg={value}", "--out", str(tmp_path / "x.safetensors"),
                              "--run-dir", str(tmp_path / "run")))
    assert line.startswith("rlpilot train: error: --env-kwargs goal_range_deg: expected a YAML value, got '[&a [")
    assert "an alias *a" in line and len(line) < 500


def test_a_value_with_a_huge_repr_is_shown_cut(tmp_path):
    f = tmp_path / "wide.yml"
    f.write_text("rlpilot/Pitch-v0:\n  env_kwargs: {goal_range_deg: [" + ", ".join(["1"] * 20_000) + "]}\n")
    with pytest.raises(ValueError) as e:
        load_hyperparams(f, "rlpilot/Pitch-v0", "ddpg")
    msg = str(e.value)
    assert "expected tuple[float, float]" in msg and len(msg) < 300 and "\n" not in msg
    with pytest.raises(ValueError) as e:
        parse_env_kwargs(["goal_range_deg=" + "9" * 5000], "pitch")  # Python refuses int("9" * 5000)
    assert "--env-kwargs goal_range_deg: expected a YAML value" in str(e.value) and len(str(e.value)) < 500


@pytest.mark.timeout(10)
def test_a_special_or_huge_hyperparams_file_is_refused_before_it_is_read(tmp_path):
    big = tmp_path / "big.yml"
    with open(big, "wb") as fh:
        fh.truncate(2 << 30)  # sparse
    for path, expected in (("/dev/zero", "got a device; not read"), (tmp_path, "got a directory; not read"),
                           (big, "of at most 1 MiB")):
        with pytest.raises(ValueError, match="expected a hyper-parameter file") as e:
            load_hyperparams(path, "rlpilot/Pitch-v0", "ddpg")
        assert expected in str(e.value)


def test_bounded_repr_costs_what_it_shows():
    x: list = ["lol"] * 9
    for _ in range(9):
        x = [x] * 9  # 9**10 leaves, shared
    t0 = time.process_time()
    text = bounded_repr(x)
    assert time.process_time() - t0 < 5.0  # a generous bound; the unbounded repr would never end
    assert len(text) <= 60 and text.startswith("[[[[")
    s = bounded_repr("a" * 10**6, 20)
    assert len(s) <= 20 and s.startswith("'aaaa")
    assert bounded_repr(10**5000) == "<int of 16610 bits>"
    assert bounded_repr({"k": [1.5, None, True]}) == "{'k': [1.5, None, True]}"


# ------------------------------------------------------------------ 15b: memory
@pytest.mark.timeout(60)
def test_a_replay_buffer_too_big_for_this_machine_is_one_line(tmp_path):
    f = tmp_path / "huge.yml"
    f.write_text(f"rlpilot/Pitch-v0:\n  buffer_size: {10**12}\n")
    line = one_line(train_cli("--hyperparams", str(f), "--out", str(tmp_path / "x.safetensors"),
                              "--run-dir", str(tmp_path / "run"), timeout=50))
    assert "expected hyper-parameters that fit in memory, got replay buffer (buffer_size 1000000000000" in line
    assert "TiB needed" in line and "available (MemAvailable)" in line
    assert not (tmp_path / "run").exists()


@pytest.mark.timeout(60)
@pytest.mark.parametrize("algo", ["ddpg", "ppo"])
def test_too_many_envs_for_this_machine_is_one_line(tmp_path, algo):
    line = one_line(train_cli("--algo", algo, "--n-envs", str(10**7), "--out", str(tmp_path / "x.safetensors"),
                              "--run-dir", str(tmp_path / "run"), timeout=50))
    assert "expected hyper-parameters that fit in memory" in line and "environments (n_envs 10000000)" in line
    assert "GiB needed" in line and "available (MemAvailable)" in line


def test_the_estimate_follows_sb3s_buffers():
    cfg = dataclasses.replace(TRAIN_PRESETS[("default", "ddpg")], buffer_size=1000, n_envs=4)
    (buf, b), (envs, e) = needed_bytes(cfg, 5, 1)
    assert b == 1000 * (2 * 5 + 1 + 3) * 4  # obs, next obs, action, reward, done, timeout in float32
    assert "replay buffer" in buf and "n_envs 4" in envs and e > 4 * 4096
    ppo = dataclasses.replace(TRAIN_PRESETS[("default", "ppo")], n_steps=16, n_envs=2)
    assert needed_bytes(ppo, 5, 1)[0][1] == 16 * 2 * (5 + 1 + 6) * 4
    check_memory(cfg, "pitch", available=1 << 30)  # fits: no error
    with pytest.raises(ValueError, match=r"KiB needed, 1\.0 KiB available \(MemAvailable\)"):
        check_memory(cfg, "pitch", available=1024)


def test_dump_hyperparams_replaces_the_file_atomically_and_never_through_a_planted_link(tmp_path):
    """A symlink planted at FILE.tmp (the old temp name) is never followed: its target stays."""
    from rlpilot.rl.hyperparams import dump_hyperparams, resolve_train_config

    target = tmp_path / "precious.txt"
    target.write_text("keep me\n")
    out = tmp_path / "hp.yml"
    (tmp_path / "hp.yml.tmp").symlink_to(target)
    cfg = resolve_train_config("pitch", "default", "ddpg")
    dump_hyperparams(cfg, "rlpilot/Pitch-v0", out)
    assert target.read_text() == "keep me\n" and out.is_file() and not out.is_symlink()
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".hp.yml.")] == []  # no temp left


def test_env_kwargs_give_a_list_of_names_where_the_task_wants_a_tuple_of_them():
    from rlpilot.rl.task_options import parse_env_kwargs as parse

    pytest.importorskip("jsbsim")
    assert parse(["turbulence_levels=[none,light]"], "6dof") == {"turbulence_levels": ("none", "light")}
    with pytest.raises(ValueError, match=r"expected tuple\[str, \.\.\.\]"):
        parse(["turbulence_levels=[none,3]"], "6dof")
