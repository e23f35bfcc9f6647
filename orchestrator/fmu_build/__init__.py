"""The FMU build chain: what ships inside every FMU.

The build (:mod:`.build`), the modules that make the FMUs load in every host (:mod:`.embedding`,
the boot module :mod:`.fmu_boot`, the native FMI wrapper :mod:`.native_build` and its C sources
in ``native/``, :mod:`.host_support`), the shipped compiled kernels (:mod:`.jitcache`,
:mod:`.kernel_pickles`), the FMI 3.0 variants (:mod:`.fmi3_build`) and the hand-off of an FMU
to a host without this package (:mod:`.handoff`).
"""
