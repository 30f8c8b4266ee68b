"""Sensitivity of the MuJoCo replay of the paper plan to its contact and
integration settings: each row changes one setting from the defaults
(wholearm.mjcf_defaults()) and prints, open loop and tracked, the final
error against the goal and the largest deviation from the verifier's
rollout with the same controller. The README's "MuJoCo" table comes from
this script: python examples/mujoco_sweep.py
"""

import wholearm
from wholearm import replay

VARIANTS = [
    ("defaults", {}),
    ("cone pyramidal", {"cone": "pyramidal"}),
    ("impratio 1", {"impratio": 1.0}),
    ("impratio 100", {"impratio": 100.0}),
    ("solref 0.02 (MuJoCo default)", {"solref": [0.02, 1.0]}),
    ("solref 0.0005", {"solref": [0.0005, 1.0]}),
    ("solimp 0.9 0.95 (MuJoCo default)", {"solimp": [0.9, 0.95, 0.001, 0.5, 2.0]}),
    ("substeps 1 (h = 1 ms)", {"substeps": 1}),
    ("substeps 8", {"substeps": 8, "solref": [0.002, 1.0]}),
    ("capsule 1 mm", {"capsule_radius_m": 1e-3}),
    ("capsule 5 mm", {"capsule_radius_m": 5e-3}),
]


def main() -> None:
    p = wholearm.plan(wholearm.Scenario.paper())
    print(
        "| variant | open loop: final error mm / deg | max vs verifier mm / deg | tracked: final error mm / deg | max vs verifier mm / deg | tracked: max joint vs verifier mrad | tracked: max penetration mm |"
    )
    print("|---|---|---|---|---|---|---|")
    for name, settings in VARIANTS:
        row = [name]
        for tracking in (False, True):
            c = replay.compare(p, tracking=tracking, **settings)
            m = c["mujoco"]
            row.append(f"{m['final_position_error_m'] * 1e3:.3f} / {m['final_angle_error_deg']:.3f}")
            row.append(f"{c['max_mujoco_vs_verifier_position_m'] * 1e3:.3f} / {c['max_mujoco_vs_verifier_angle_deg']:.3f}")
        row.append(f"{c['max_mujoco_vs_verifier_joint_rad'] * 1e3:.2f}")
        row.append(f"{c['mujoco_max_penetration_m'] * 1e3:.4f}")
        print("| " + " | ".join(row) + " |", flush=True)


if __name__ == "__main__":
    main()
