"""User studies (thesis ch. 5, 7.3, 8.4): definitions, running them on a rig,
and analysing them from the logs. See README.md in this folder."""
from hhr.studies.design import Condition, Study, Task, Trial, balanced_latin_square, load, one_change_orders

__all__ = ["Condition", "Study", "Task", "Trial", "balanced_latin_square", "load", "one_change_orders"]
