"""urik: Cartesian pose paths to continuous joint trajectories for UR-like arms, through
singularities (Boschi et al., "Handling Transitions Across Singularities for UR-Like Serial
Robots", RA-L 2026)."""

from __future__ import annotations

__version__ = "0.1.0"
