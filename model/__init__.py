"""trackcal.model: the signal chain and the vehicle model as pure array functions.

No file I/O, no YAML, no optimiser and no plotting live here. The physics is
written once against :mod:`trackcal.model.ops` so that numpy and CasADi share it.
"""
