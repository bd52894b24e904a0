"""``Simulation``: grains, walls, a contact model and an integrator, over the numba kernels.

State is kept as structure-of-arrays (positions ``[N, 2]`` [length], angles ``[N]`` [rad],
velocities ``[N, 2]`` [length/time], angular velocities ``[N]`` [rad/time]). ``run()`` hands
chunks of steps to ``spheropoly.kernels.integrate.advance`` (no Python per step) and turns the
kernels' stop codes into exceptions that name the grains, the step and the likely cause.

The class is put together from one module per concern (``core``: the constructor;
``building``, ``checks``, ``arrays``: a scene and its arrays; ``stepping``: kernel calls and
stop codes; ``reading``: the state and diagnostics); a checkpoint (spheropoly.studies.checkpoint)
names it ``spheropoly.simulation:Simulation``, wherever its code lives.
"""

from .core import Simulation

__all__ = ["Simulation"]
