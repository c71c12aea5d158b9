"""The rejection codes under their old module name, for ``runtime.stack`` only.

The planning kernels live in modules of one concept each: ``terrain_kernels``
(cells under a box), ``feasibility_kernels`` (R1-R3 and the rejection codes),
``lattice_kernels`` (A*'s foothold lattice), ``dial_kernels`` (Dial's search
behind the lattice and per-foot bounds), ``rrt_kernels`` (tree growth and
its nearest-vertex index) and ``astar_kernels``. ``runtime.stack`` still
imports the codes from here; import them from ``feasibility_kernels``.
"""

from runtime.planning.feasibility_kernels import CODE_NAMES, CODE_OK

__all__ = ["CODE_NAMES", "CODE_OK"]
