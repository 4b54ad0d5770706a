import re
from glob import glob
from pathlib import Path

from setuptools import find_packages, setup

PACKAGE = "hrp_qp_control"
# The one version string is package.xml's (ROS reads it there); hrp_qp_control.__version__ reads
# the installed metadata this sets.
VERSION = re.search(r"<version>([^<]+)</version>", (Path(__file__).parent / "package.xml").read_text()).group(1)


def tree(folder, pattern="*"):
    return [f for f in glob(f"{folder}/{pattern}")]


setup(
    name=PACKAGE,
    version=VERSION,
    packages=find_packages(exclude=["test", "test.*"]),
    # PEP 561: type checkers read the packages' own annotations
    package_data={PACKAGE: ["py.typed"], "sim_bridge": ["py.typed"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", tree("config", "*.yaml")),
        (f"share/{PACKAGE}/config/scenarios", tree("config/scenarios", "*.yaml")),
        (f"share/{PACKAGE}/config/robots", tree("config/robots", "*.yaml")),
        (f"share/{PACKAGE}/launch", tree("launch", "*.py")),
        (f"share/{PACKAGE}/models", tree("models", "*.xml")),
        (f"share/{PACKAGE}/models/talos", tree("models/talos")),
        (f"share/{PACKAGE}/models/h1", tree("models/h1")),
    ],
    python_requires=">=3.10",
    install_requires=[
        "numpy>=2,<3",
        "pin==4.1.*",
        "proxsuite==0.8.*",
        "daqp>=0.11,<0.12",  # the default QP backend (qp.solver, docs/solvers.md)
        "mujoco==4.0.*",
        "cyclonedds==11.0.*",
        "rosbags==0.11.*",
        "mcap>=1.2,<2",
        "matplotlib>=3.8",
        "PyYAML>=6",
        "setuptools",
    ],
    extras_require={
        "test": [
            # Jazzy's launch_testing (3.4.x) and launch_pytest load their pytest plugins in every
            # pytest that sees ROS: pytest >= 9.2 refuses launch_testing's hook (it stops at
            # start) and launch_pytest's fixtures fail from 8.4 on.
            "pytest>=8.0,<8.4",
            "pytest-timeout>=2",
            "hypothesis>=6.100",
            "colcon-core>=0.17",
            "colcon-ros>=0.5",
            "dask[distributed]>=2024.1",
        ],
        "cluster": ["dask[distributed]>=2024.1"],
        # The QP assembly's kernels compiled (controller/qp/kernels.py); without it, its numpy version.
        "fast": ["numba>=0.60"],
        # The other QP backends of qp.solver (controller/qp/backends.py); proxsuite and daqp are required.
        "solvers": ["quadprog>=0.1.13,<0.2", "piqp>=0.6,<0.8"],
        "lint": ["ruff==0.17.*", "mypy==2.4.*"],
        # make docs: the API reference (docs/api/) from the docstrings
        "docs": ["pdoc>=15,<17"],
    },
    zip_safe=False,  # PEP 561: a zipped egg hides py.typed from type checkers
    maintainer="hrp_qp_control maintainers",
    maintainer_email="maintainers@hrp-qp-control.invalid",
    description="Whole-body QP torque control with integral gains for humanoids (ROS 2 Jazzy).",
    license="BSD-3-Clause",
    entry_points={
        "console_scripts": [
            "sim_bridge = sim_bridge.bridge_node:main",
            "controller = hrp_qp_control.nodes.controller_node:main",
            "task_manager = hrp_qp_control.nodes.task_manager_node:main",
            "hrpqp = hrp_qp_control.cli:main",
        ],
    },
)
