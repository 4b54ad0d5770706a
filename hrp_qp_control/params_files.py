"""The params files generated from their parameters' definitions (core/param_schema.py).

python -m hrp_qp_control.params_files    # rewrite them in the source tree's config/
"""

from __future__ import annotations

import sys
from pathlib import Path

from .core.param_schema import Schema


def schemas() -> dict[str, Schema]:
    """params file name (under config/) -> the definitions it is generated from."""
    from sim_bridge.param_defs import SIM_BRIDGE_PARAMS

    from .core.controller_params import CONTROLLER_PARAMS
    from .core.task_manager_params import TASK_MANAGER_PARAMS

    return {
        "controller.yaml": CONTROLLER_PARAMS,
        "task_manager.yaml": TASK_MANAGER_PARAMS,
        "sim_bridge.yaml": SIM_BRIDGE_PARAMS,
    }


def main() -> int:
    for file_name, schema in schemas().items():
        path = Path(__file__).resolve().parents[1] / "config" / file_name
        path.write_text(schema.params_file())
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
