"""Write ``tests/fixtures/preset_fingerprints.json``: episode fingerprints of the paper presets.

Run from the repository root: ``python scripts/record_preset_fingerprints.py``. It was run
once on the Python-defined presets (commit recorded in the file) before they became bundled
YAML scenario files; ``tests/test_scenario_files.py`` checks that the YAML ids still give
these exact episodes. Re-run it only for a deliberate change of a preset, and say so.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from fingerprints import N_STEPS, PRESET_IDS, SEEDS, fingerprint  # noqa: E402

import dpf_gym  # noqa: E402,F401


def main() -> int:
    commit = subprocess.run(
        ["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True, text=True, check=False
    ).stdout.strip()
    records = {
        env_id: {str(seed): fingerprint(env_id, seed) for seed in SEEDS} for env_id in PRESET_IDS
    }
    out = ROOT / "tests" / "fixtures" / "preset_fingerprints.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    from dpf_gym.maps.presets import MAX_EPISODE_STEPS, PRESETS

    names = {env_id: dpf_gym.ENV_IDS[env_id] for env_id in PRESET_IDS}
    payload = {
        "recorded_at_commit": commit,
        "n_steps": N_STEPS,
        "fingerprints": records,
        # the configs themselves, so that a failure names the field that changed
        "configs": {env_id: repr(PRESETS[name]) for env_id, name in names.items()},
        "max_episode_steps": {env_id: MAX_EPISODE_STEPS[name] for env_id, name in names.items()},
    }
    out.write_text(json.dumps(payload, indent=1, sort_keys=True) + "\n")
    print(f"wrote {out} ({sum(len(v) for v in records.values())} episodes)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
