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
S_SLOW = 7  # collisions made elastic by collapse.elastic_below (slower than it)
N_STATS = 8

# columns of ``pcache``, each particle's last plate prediction (predict); the row is valid while
# the particle's collision counter equals its PC_COUNT (-1: predict afresh)
PC_LO = 0  # no plate contact before this time (band entry)
PC_HI = 1  # a plate contact by this time (the band's far side)
PC_TIME = 2  # the search's answer: contact or check-event time (inf: none before PC_HORIZON)
PC_HORIZON = 3  # the horizon that search went to (-inf: no search yet)
PC_FACE = 4  # the search's face (f, or f + 2 d for a check event; -1 for none)
PC_COUNT = 5
PC_WIDTH = 6
