"""Analysis: output turned into J19's quantities and figures.

series (x_f, y_t, kinetic energies, flow-depth profiles), fluid_energy (the fluid's
kinetic energies, J19 eq. 25), figures (matplotlib), report (a case's post/ tables
and figures/).
"""

__all__: list[str] = []
