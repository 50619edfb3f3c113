"""A node's parameters, declared once: one table per node, read by the node's declarations
(``EyehandNode.declare_table``), by its ROS-free core step's defaults and by its ``replay_step``.

    PARAMETERS = (
        Parameter('centre_region', 0.0025, 'Centre region as a fraction of the input image area', range=(0.0, 1.0)),
        Parameter('bag_path', '', 'Record ... (empty: off)', step=False),
    )
    DEFAULTS = defaults(PARAMETERS)

ROS-free: the checks are plain functions of the value.
"""
import dataclasses


@dataclasses.dataclass(frozen=True)
class Parameter:
    """One parameter: ``check(value)`` returns None or why a value is refused; ``relation(value, values)``
    the same against the parameters declared before it; ``range`` (lo, hi) goes into the descriptor and is
    enforced; ``step``: passed by name to the node's core step (and its replay_step)."""

    name: str
    default: object
    description: str
    check: object = None
    range: tuple = None
    relation: object = None
    step: bool = True
    read_only: bool = True


def defaults(table):
    """name -> default of every parameter in ``table``."""
    return {p.name: p.default for p in table}


def step_keywords(table, overrides=None):
    """The core step's keywords: the defaults of the table's step parameters with ``overrides`` applied;
    a name that is not one of them is a TypeError (as a wrong keyword is)."""
    values = {p.name: p.default for p in table if p.step}
    unknown = sorted(set(overrides or {}) - set(values))
    if unknown:
        raise TypeError(f'unknown parameter(s) {", ".join(unknown)}; the step takes {", ".join(values)}')
    values.update(overrides or {})
    return values
