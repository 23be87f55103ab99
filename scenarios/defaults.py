"""Physical parameters the paper does not give (docs/spec.md §1), each defined once, with its reason.

docs/spec.md §1 allows tuning only ``WORKER_SPEED`` (0.1-0.3 km/min) and ``FULL_POWER``
(20-40 km), once, to put HoAs-PALN's default-scenario completion in the 75-90 %
band. The chosen values and the measurement behind them are in docs/model.md.
"""

from __future__ import annotations

#: Multirotor survey UAVs cruise at 10-20 m/s; 1 km/min (16.7 m/s) is mid-range.
UAV_SPEED = 1.0

#: Charging vans on rubble-strewn post-disaster streets: 30 km/h.
VEHICLE_SPEED = 0.5

#: A responder on a bicycle or trail motorbike over debris-strewn streets: 18 km/h.
#: Tuned once within docs/spec.md's 0.1-0.3 km/min (docs/model.md, "Calibration").
WORKER_SPEED = 0.3

#: Fullpower: 40 km of flight (40 min at 1 km/min, an enterprise survey multirotor's
#: endurance); UAVs start full. Tuned once within docs/spec.md's 20-40 km (docs/model.md).
FULL_POWER = 40.0

#: Radio and sensing range of every agent, km (paper default Radius = 8).
RADIUS = 8.0

#: Span over which generated online windows are drawn (docs/spec.md §1).
SPAN_MIN = 240.0

#: Decision interval and mission length, minutes (paper defaults).
INTERVAL_MIN = 5.0
LIMIT_TIME_MIN = 180.0
