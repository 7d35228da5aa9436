"""igate.control: arbitration and the pure control laws (issue 6).

* ``modes``     — the modes and their fixed priority (failsafe > link > gesture > face > search > hover)
* ``inputs``    — ``ArbiterInputs`` / ``FaceTarget``: what one tick sees (times on the injected clock)
* ``arbiter``   — ``arbitrate(inputs, state, now, cfg) -> (Decision, state)``, pure; ``rearm_failsafe``
* ``commands``  — ``RcCommand`` (Tello rc a b c d axes and signs) and the gesture → RC table
* ``follow``    — the face-follow proportional law
* ``search``    — the one-sweep-per-absence-episode search
* ``failsafe``  — battery and link-health predicates, the re-arm check
"""
