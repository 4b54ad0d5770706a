"""Whole-body QP torque control with integral gains (Cisneros et al., IROS 2018)."""

from importlib.metadata import version as _version

__version__ = _version(__name__)  # package.xml's, through setup.py
