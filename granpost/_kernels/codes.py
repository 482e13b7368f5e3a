"""Codes shared by the event-driven kernels: event kinds, wall kinds, status codes, stats slots."""

from __future__ import annotations

import numpy as np

INF = np.inf

EV_NONE = 0
EV_PAIR = 1
EV_WALL = 2
EV_SHELL = 3

WALL_PERIODIC = 0
WALL_HARD = 1
WALL_THERMAL = 2
WALL_VIBRATING = 3  # a plate z0 + A sin(omega t + phase), restitution relative to the plate

# status codes returned by run_events
ST_REACHED = 0  # next event lies beyond t_stop
ST_LOG_FULL = 1  # the event-log buffer is full
ST_MAX_EVENTS = 2  # the per-call event budget is spent
ST_NBR_OVERFLOW = 3  # a neighbour list ran out of capacity

# indices into the int64 ``stats`` array
S_PAIR = 0  # pair collisions
S_WALL = 1  # wall collisions
S_SHELL = 2  # neighbour-list rebuilds
S_STALE = 3  # stale events dropped
S_EVENTS = 4  # all events processed
S_ERRPART = 5  # particle whose list overflowed
S_TC = 6  # collisions made elastic by the TC model
N_STATS = 7
