"""Errors a user can cause: each names the offending value and what was expected."""


class JaxEnergyError(ValueError):
    """Invalid input (task file, argument, robot parameter); the CLI prints it in one line."""


class TaskError(JaxEnergyError):
    """A task file or task argument that fails validation."""


class UnreachableError(JaxEnergyError):
    """A task whose path leaves the arm's workspace."""


class NumericalError(JaxEnergyError):
    """A non-finite result of a whole stage (names the stage)."""


class RobotError(JaxEnergyError):
    """Robot parameters that fail validation, or a geometry a solver does not support."""


class OptionsError(JaxEnergyError):
    """A modelling or solver option outside its domain."""


class IKConvergenceError(UnreachableError):
    """The numerical IK (:mod:`jaxenergy.ik_numeric`) did not converge: the pose is out of
    reach, or the continuation from the start configuration met a singularity."""
