"""Scenarios from real point data: demand events (and optionally stations) -> a Scenario.

The recipe follows the paper's Section 5.1 ("discretize the coverage area, then
filter, classify and annotate"), with every step a documented rule:

1. **Read.** :func:`read_points` reads demand events (one row = one event at a
   latitude/longitude, optionally with a time and a weight) from a CSV, with or
   without a header row (columns by name or by number; detection knows names in
   several languages, :mod:`.columns`); :func:`read_geojson` reads GeoJSON points
   and polygon centroids; :func:`read_trajectories` reads trips (a column of
   coordinate lists) as pick-ups, drop-offs, both or every point;
   :func:`read_stations` reads stations/depots. :func:`import_file` picks the
   reader and builds in one call.
   A CSV's delimiter is detected (``,``, ``;``, tab or ``|``); where it is not the
   comma, a number written with a decimal comma (``40,7128``) is read as one.
   A row that cannot be used is reported with its line number and a reason and
   counted (:class:`ReadReport`); a file with no usable row is an error. One
   malformation is recovered instead, and reported as such: a row one field
   short in which two numbers are glued by the second one's sign
   (``41.16-8.67``) has that field split in two.
2. **Project** to km with :class:`scenarios.geo.LocalProjection` (transverse
   Mercator centred on the data, or a named CRS).
3. **Crop** to a latitude/longitude box, or to a ``W x H`` km window (centred on
   a given point, or placed where it holds the most demand), or else to the
   data's extent. Events outside the area are counted, not used.
4. **Discretize** the area into ``cell_km`` cells. A cell's demand is its event
   count, or the ``sum``/``max``/``mean`` of the events' weights.
5. **Tasks** are the ``K`` cells of highest demand (ties: lower row, then lower
   column). A task sits at its cell's events' (weighted) centroid, or, for
   ``max``, at the strongest event; its weight is 1, or the cell's aggregated
   weight when the data carry weights. Fewer occupied cells than ``K`` gives
   fewer tasks: points are never invented.
6. **Charges** are the given stations inside the area; if there are more than
   ``K``, the ``K`` with the largest catchment (the demand whose nearest
   station they are). Without stations: a weighted k-means of the demand into
   ``K`` depots, each snapped to the nearest demand event (so a charge point is
   always somewhere demand actually occurred, never in a river).
7. **Agents**: each agent draws one event (in proportion to its presence
   weight, by default uniformly), starts at a uniform point of that event's
   cell, and, if the data have times, comes online at that event's time of day,
   mapped linearly from the data's first..last time of day onto
   ``[0, span - online]``; without times ``uptime ~ U[0, span - online]`` as in
   docs/spec.md §1. Each agent's online time is ``U[online_min, online_max]``.

The modules: ``records`` (what readers produce), ``values`` and ``columns`` (parsing
and column detection), ``csvfile``, ``geojson``, ``trajectories`` (readers),
``area`` (projection and area), ``build`` (tasks, charges, agents), ``recipe``.

Every random draw comes from ``swarm.rng.generator(seed, purpose, ...)``.
"""

from scenarios.importer.build import build_scenario, coverage_warning
from scenarios.importer.csvfile import read_points, read_stations
from scenarios.importer.geojson import read_geojson
from scenarios.importer.recipe import FORMATS, import_file, read_any
from scenarios.importer.records import (
    QUOTE_BAD,
    BadRow,
    Points,
    ReadReport,
    Stations,
    nothing_usable,
    parsed_rows,
)
from scenarios.importer.spec import ImportResult, ImportSpec
from scenarios.importer.trajectories import DEMANDS, read_trajectories
from scenarios.importer.values import minute_of_day, parse_lat_lon

__all__ = ["DEMANDS", "FORMATS", "QUOTE_BAD", "BadRow", "ImportResult", "ImportSpec", "Points",
           "ReadReport", "Stations", "build_scenario", "coverage_warning", "import_file",
           "minute_of_day", "nothing_usable", "parse_lat_lon", "parsed_rows", "read_any",
           "read_geojson", "read_points", "read_stations", "read_trajectories"]
