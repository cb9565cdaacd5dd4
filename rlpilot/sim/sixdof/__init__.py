"""Six degrees of freedom on JSBSim (the ``jsbsim`` extra, imported only when an aircraft is
built): the seed aircraft written from ``aircraft.toml`` (:mod:`.seed_xml`), any aircraft the
``jsbsim`` wheel ships (``jsbsim:c172p``), JSBSim's settings, atmosphere and turbulence
(:mod:`.fdm`), rlpilot's actuators in front of each aircraft's FCS (:mod:`.actuators`), the
plant (:mod:`.plant`), trim (:mod:`.trim`) and linear modes (:mod:`.modes`). docs/sixdof.md."""
