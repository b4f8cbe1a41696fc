# The old name of the fake time module.
from time import *  # noqa: F403
from time import advance, now, schedule, set_now  # noqa: F401
