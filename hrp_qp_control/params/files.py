"""The params files generated from their parameters' definitions (params/schema.py).

python -m hrp_qp_control.params.files    # rewrite them in the source tree's config/
"""

from __future__ import annotations

import sys
from pathlib import Path

from .schema import Schema


def schemas() -> dict[str, Schema]:
    """params file name (under config/) -> the definitions it is generated from."""
    from sim_bridge.param_defs import SIM_BRIDGE_PARAMS

    from .controller import CONTROLLER_PARAMS
    from .task_manager import TASK_MANAGER_PARAMS

    return {
        "controller.yaml": CONTROLLER_PARAMS,
        "task_manager.yaml": TASK_MANAGER_PARAMS,
        "sim_bridge.yaml": SIM_BRIDGE_PARAMS,
    }


def main() -> int:
    for file_name, schema in schemas().items():
        path = Path(__file__).resolve().parents[2] / "config" / file_name
        path.write_text(schema.params_file())
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
