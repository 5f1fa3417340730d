# SPDX-License-Identifier: Apache-2.0
"""USD export (and, in later releases, scene authoring) for newton-nonlocal."""

from .writer import ParticleUsdWriter

__all__ = ["ParticleUsdWriter"]
