"""Tasks made of sub-actions in any order (thesis §7.2, §5.1): segment, learn each apart, learn their order.

A task file's ``subactions`` section declares them (each grasps one object), or they are found from the
demonstrations' grasps (:mod:`.segment`); each is learned as its own skill on its segments (:mod:`.learn`);
the order between them is a partial order with the spread of its timing (:mod:`.order`); reproduction picks
an order the partial order allows and runs the sub-skills back to back (:mod:`.reproduce`); :mod:`.chain`
is ``dbnimit demo`` for such a task. See docs/tasks.md, "Sub-actions in any order".
"""

from .learn import SubactionSkills, learn_subactions, subtask
from .order import TemporalOrder, choose_order, learn_order
from .reproduce import SequencePlan, reproduce_subactions
from .segment import Segment, grasp_intervals, segment_demonstration
from .spec import Subaction, SubactionsSpec, parse_subactions

__all__ = ["Subaction", "SubactionsSpec", "parse_subactions", "Segment", "grasp_intervals", "segment_demonstration",
           "TemporalOrder", "learn_order", "choose_order", "SubactionSkills", "learn_subactions", "subtask",
           "SequencePlan", "reproduce_subactions"]
