"""The pure core imports neither gymnasium nor highway_env."""

import subprocess
import sys

CHECK = """
import sys
import behavior_id, behavior_id.core.mmae_bank, behavior_id.core.detection
import behavior_id.core.synthetic_truth, behavior_id.core.kalman, behavior_id.core.mixture
bad = sorted(m for m in sys.modules if m.split('.')[0] in ('gymnasium', 'highway_env', 'gym'))
print(','.join(bad))
"""


def test_core_does_not_import_simulators():
    done = subprocess.run([sys.executable, "-c", CHECK], capture_output=True, text=True,
                          check=True)
    assert done.stdout.strip() == ""
