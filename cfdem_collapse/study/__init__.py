"""Studies: many cases from one spec (base scene + axes), run on a local pool or a Slurm cluster.

spec (the TOML spec), members (one scene per member, readable ids), folder
(the study folder and each member's state), local and slurm (executors),
execute (run a study), metrics and collect (one row per member), figures,
cli (`collapse study ...`).
"""

from cfdem_collapse.errors import StudyError
from cfdem_collapse.study.execute import open_study, run_study, states
from cfdem_collapse.study.members import Member, expand
from cfdem_collapse.study.spec import StudySpec, load_spec

__all__ = ["Member", "StudyError", "StudySpec", "expand", "load_spec", "open_study", "run_study", "states"]
