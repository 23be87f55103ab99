"""A channel scene: a few nodes, their traffic, one radio, run on the medium alone
(``swarm channel run``; docs/channel.md, "Scenes"). Traffic is continuous time over
``duration_s``: listed instants (``at_s``; burst k is every node's k-th instant) and
Poisson streams. Every frame is a broadcast to every other node."""

from __future__ import annotations

import math
from typing import Annotated, Any

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from swarm.radio.channel import budget
from swarm.radio.channel.medium import Medium, Receivers, Transmissions
from swarm.radio.channel.profiles import RadioProfile, load_profile
from swarm.rng import uniform_array

Finite = Annotated[float, Field(allow_inf_nan=False)]
#: the radius a scene's radius-scaled profile is calibrated to when it gives none (km):
#: the emulator's default Radius
DEFAULT_RADIUS_KM = 8.0
#: at most this many frames in one scene (a bound on what a document can ask for)
MAX_FRAMES = 2_000_000


class SceneNode(BaseModel):
    model_config = ConfigDict(extra="allow", frozen=True)
    id: Annotated[int, Field(ge=0, strict=True)]
    x_m: Finite
    y_m: Finite


class SceneTraffic(BaseModel):
    """One node's frames: at listed instants, or a Poisson stream between from_s and to_s."""

    model_config = ConfigDict(extra="allow", frozen=True)
    node: Annotated[int, Field(ge=0, strict=True)]
    bytes: Annotated[int, Field(ge=0, le=65535, strict=True)]
    at_s: list[Annotated[float, Field(ge=0, allow_inf_nan=False)]] | None = None
    poisson_per_s: Annotated[float, Field(gt=0, allow_inf_nan=False)] | None = None
    from_s: Annotated[float, Field(ge=0, allow_inf_nan=False)] = 0.0
    to_s: Annotated[float, Field(ge=0, allow_inf_nan=False)] | None = None

    @model_validator(mode="after")
    def _one_kind(self) -> SceneTraffic:
        if (self.at_s is None) == (self.poisson_per_s is None):
            raise ValueError("give at_s or poisson_per_s")
        if self.to_s is not None and self.to_s < self.from_s:
            raise ValueError(f"to_s ({self.to_s}) is before from_s ({self.from_s})")
        return self


class Scene(BaseModel):
    """``radio`` is a profile name or document; ``radius_m`` calibrates a profile whose link
    budget is scaled to a radius (default 8 km)."""

    model_config = ConfigDict(extra="allow", frozen=True)
    radio: str | dict[str, Any]
    nodes: Annotated[list[SceneNode], Field(min_length=1)]
    traffic: list[SceneTraffic]
    duration_s: Annotated[float, Field(gt=0, allow_inf_nan=False)]
    seed: Annotated[int, Field(ge=0, strict=True)] = 0
    radius_m: Annotated[float, Field(gt=0, allow_inf_nan=False)] | None = None

    @model_validator(mode="after")
    def _refs(self) -> Scene:
        ids = [n.id for n in self.nodes]
        if len(set(ids)) != len(ids):
            raise ValueError("nodes: two nodes have the same id")
        known = set(ids)
        for i, t in enumerate(self.traffic):
            if t.node not in known:
                raise ValueError(f"traffic.{i}.node: no node has id {t.node}")
        return self


def parse_scene(doc: Any, where: str = "") -> Scene:
    if not isinstance(doc, dict):
        raise ValueError(f"{where}a scene is a JSON object")
    try:
        return Scene.model_validate(doc)
    except ValidationError as err:
        first = err.errors()[0]
        loc = ".".join(str(p) for p in first["loc"])
        msg = first["msg"].removeprefix("Value error, ")
        raise ValueError(f"{where}{loc + ': ' if loc else ''}{msg}") from None


def scene_profile(scene: Scene) -> RadioProfile:
    prof = load_profile(scene.radio)
    if prof.kind == "ideal":
        raise ValueError("radio: the ideal radio has no medium to run a scene on")
    radius = (scene.radius_m / 1000.0) if scene.radius_m is not None else DEFAULT_RADIUS_KM
    return budget.scaled_to_radius(prof, radius)


def scene_frames(scene: Scene) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64],
                                        NDArray[np.int64]]:
    """(node id, bytes, ready time, burst index or -1) of every frame in the scene."""
    node, nb, ready, burst = [], [], [], []
    for i, t in enumerate(scene.traffic):
        if t.at_s is not None:
            times = np.asarray(t.at_s, dtype=np.float64)
            times = times[times < scene.duration_s] if len(times) else times
            idx = np.arange(len(t.at_s))[: len(times)]
            b = idx
        else:
            end = min(t.to_s if t.to_s is not None else scene.duration_s, scene.duration_s)
            rate = float(t.poisson_per_s or 0.0)
            expect = rate * max(end - t.from_s, 0.0)
            if expect > MAX_FRAMES:
                raise ValueError(f"traffic.{i}: {expect:.0f} frames expected, more than "
                                 f"{MAX_FRAMES}")
            k = int(expect + 10 * math.sqrt(expect) + 20)
            u = uniform_array(scene.seed, "scene-poisson", t.node, i, np.arange(k))
            times = t.from_s + np.cumsum(-np.log1p(-u) / rate)
            while len(times) and times[-1] < end:  # (practically never) draw on
                u = uniform_array(scene.seed, "scene-poisson", t.node, i, np.arange(k, 2 * k))
                times = np.concatenate([times, times[-1] + np.cumsum(-np.log1p(-u) / rate)])
                k *= 2
            times = times[times < end]
            b = np.full(len(times), -1)
        node.append(np.full(len(times), t.node))
        nb.append(np.full(len(times), t.bytes))
        ready.append(times)
        burst.append(np.asarray(b, dtype=np.int64))
    if sum(len(r) for r in ready) > MAX_FRAMES:
        raise ValueError(f"traffic: more than {MAX_FRAMES} frames")
    def ints(xs: list[Any]) -> NDArray[np.int64]:
        return np.concatenate(xs).astype(np.int64) if xs else np.zeros(0, dtype=np.int64)

    times = np.concatenate(ready).astype(np.float64) if ready else np.zeros(0)
    return ints(node), ints(nb), times, ints(burst)


def _pct(x: NDArray[np.float64], q: float) -> float | None:
    return None if not len(x) else round(float(np.percentile(x, q)), 6)


def run_scene(scene: Scene) -> dict[str, Any]:
    """Run the scene on its radio; the output document of ``swarm channel run --json``."""
    prof = scene_profile(scene)
    node, nb, ready, burst = scene_frames(scene)
    ids = np.asarray([n.id for n in scene.nodes], dtype=np.int64)
    xs = np.asarray([n.x_m for n in scene.nodes])
    ys = np.asarray([n.y_m for n in scene.nodes])
    place = np.argsort(ids, kind="stable")

    def row_of(v: NDArray[np.int64]) -> NDArray[np.int64]:  # node ids -> their row in ids
        return np.asarray(place[np.searchsorted(ids[place], v)], dtype=np.int64)

    rows = row_of(node) if len(node) else np.zeros(0, dtype=np.int64)
    medium = Medium(prof, scene.seed)
    out = medium.run(0, 0, Transmissions(node, xs[rows], ys[rows], nb, ready),
                     Receivers(ids, xs, ys))
    f, r = out.tx, out.receiver
    delay_ms = (out.end_s - ready[f]) * 1e3
    # per link (sender, receiver): counts and delay percentiles, grouped by sorting
    nn = len(ids)
    sk = rows[f]
    rk = row_of(r) if len(r) else np.zeros(0, dtype=np.int64)
    link = sk * nn + rk
    dl = out.delivered
    sent_by = np.bincount(rows, minlength=nn)
    got = np.bincount(link[dl], minlength=nn * nn)
    # the delays in order within each link: sorted by delay, then (stably) by link, which
    # is a radix sort where the link numbers fit 16 bits (what np.lexsort gives, faster)
    dkey, dval = link[dl], delay_ms[dl]
    by_delay = np.argsort(dval)
    lk = dkey[by_delay]
    order = by_delay[np.argsort(lk.astype(np.int16) if nn * nn <= 2**15 else lk, kind="stable")]
    dk, dv = dkey[order], dval[order]
    first = np.searchsorted(dk, np.arange(nn * nn))
    pairs = np.unique(link)

    def pct(q: float) -> NDArray[np.float64]:
        n = got[pairs]
        pos = (n - 1) * q / 100.0
        lo = np.floor(pos).astype(np.int64)
        hi = np.minimum(lo + 1, np.maximum(n - 1, 0))
        base = first[pairs]
        ok = n > 0
        v_lo = np.where(ok, dv[np.minimum(base + lo, max(len(dv) - 1, 0))], 0.0) if len(dv) \
            else np.zeros(len(pairs))
        v_hi = np.where(ok, dv[np.minimum(base + hi, max(len(dv) - 1, 0))], 0.0) if len(dv) \
            else np.zeros(len(pairs))
        return np.asarray(v_lo + (v_hi - v_lo) * (pos - lo))

    p50, p99 = pct(50), pct(99)
    links = []
    for j, lk in enumerate(pairs.tolist()):
        n = int(got[lk])
        links.append({"sender": int(ids[lk // nn]), "receiver": int(ids[lk % nn]),
                      "sent": int(sent_by[lk // nn]), "delivered": n,
                      "delay_ms_p50": round(float(p50[j]), 6) if n else None,
                      "delay_ms_p99": round(float(p99[j]), 6) if n else None})
    bursts = []
    nrx = len(ids) - 1
    if (burst >= 0).any():
        nb_ = int(burst.max()) + 1
        bk = burst[f]
        inb = bk >= 0
        senders = np.bincount(burst[burst >= 0], minlength=nb_)
        t0 = np.full(nb_, np.inf)
        np.minimum.at(t0, burst[burst >= 0], ready[burst >= 0])
        dmask = inb & dl
        n_ok = np.bincount(bk[dmask], minlength=nb_)
        last = np.full(nb_, -np.inf)
        np.maximum.at(last, bk[dmask], out.end_s[dmask])
        for k in np.flatnonzero(senders).tolist():
            bursts.append({"index": k, "senders": int(senders[k]),
                           "delivered_fraction": round(float(n_ok[k]) / (int(senders[k]) * nrx), 6)
                           if nrx else 0.0,
                           "completion_ms": round((float(last[k]) - float(t0[k])) * 1e3, 6)
                           if n_ok[k] else None})
    # air occupancy: the union of the frames' intervals on the air, over the duration
    start = np.full(len(node), np.nan)
    start[out.tx] = out.start_s
    sent = ~np.isnan(start)
    air = np.asarray(prof.airtime_s(nb), dtype=np.float64) if len(nb) else np.zeros(0)
    iv = np.stack([start[sent], start[sent] + air[sent]], axis=1) if sent.any() else np.zeros((0, 2))
    busy = 0.0
    if len(iv):
        # the union of the intervals: sorted by start, a new stretch wherever a start comes
        # after every end so far; each stretch from its first start to its last end
        iv = iv[np.argsort(iv[:, 0])]
        reach = np.maximum.accumulate(iv[:, 1])
        opens = np.flatnonzero(np.concatenate([[True], iv[1:, 0] > reach[:-1]]))
        closes = np.concatenate([opens[1:] - 1, [len(iv) - 1]])
        for length in (reach[closes] - iv[opens, 0]).tolist():  # (summed in order)
            busy += length
    counts = np.bincount(out.cause, minlength=6).tolist()
    return {
        "radio": prof.name,
        "frames": len(node),
        "links": links,
        "bursts": bursts,
        "collisions": int(counts[2]),
        "airtime_fraction": round(busy / scene.duration_s, 6),
        "causes": {"delivered": counts[0], "snr": counts[1], "collision": counts[2],
                   "burst": counts[3], "half_duplex": counts[4], "queue": counts[5]},
    }


def link_sweep(profile: RadioProfile, body_bytes: int, distances_m: NDArray[np.float64],
               radius_km: float = DEFAULT_RADIUS_KM) -> list[dict[str, float]]:
    """Mean delivery ratio, received power and SNR of a lone frame per distance."""
    prof = budget.scaled_to_radius(profile, radius_km)
    from swarm.radio.channel.link import noise_dbm

    ratio = budget.delivery_ratio(prof, distances_m, body_bytes)
    rx = budget.mean_rx_dbm(prof, distances_m)
    n = noise_dbm(prof.bandwidth_hz, prof.noise_figure_db)
    return [{"distance_m": round(float(d), 6), "delivery_ratio": round(float(q), 6),
             "rx_dbm": round(float(p), 3), "snr_db": round(float(p - n), 3)}
            for d, q, p in zip(distances_m, ratio, rx, strict=True)]


# ---------------------------------------------------------------- the output, for its schema
class LinkRow(BaseModel):
    sender: int = Field(description="node id of the sender")
    receiver: int = Field(description="node id of the receiver")
    sent: int = Field(description="frames the sender sent (every one a broadcast)")
    delivered: int = Field(description="of them, frames this receiver got")
    delay_ms_p50: float | None = Field(description="median delay from ready at the sender to "
                                                   "received, ms (null: nothing delivered)")
    delay_ms_p99: float | None = Field(description="99th percentile of that delay, ms")


class BurstRow(BaseModel):
    index: int = Field(description="k: every node's k-th at_s instant")
    senders: int = Field(description="frames in the burst")
    delivered_fraction: float = Field(description="receptions delivered / (senders x (nodes - 1))")
    completion_ms: float | None = Field(description="from the burst's earliest ready time to its "
                                                    "last delivery, ms (null: nothing delivered)")


class ChannelOutput(BaseModel):
    radio: str = Field(description="the profile's name")
    frames: int = Field(description="frames in the scene")
    links: list[LinkRow]
    bursts: list[BurstRow]
    collisions: int = Field(description="receptions lost to interference (cause 2)")
    airtime_fraction: float = Field(description="share of duration_s in which some frame was "
                                                "on the air")
    causes: dict[str, int] = Field(description="every (frame, receiver) reception by outcome: "
                                               "delivered, snr, collision, burst, half_duplex, "
                                               "queue")


SCENE_FIELDS = {
    "radio": "a shipped profile's name (swarm channel profiles) or a profile document",
    "nodes": "the nodes: id (integer), x_m and y_m (metres)",
    "traffic": "per node, frames at listed instants (at_s) or a Poisson stream "
               "(poisson_per_s from from_s to to_s); bytes is the body, as the emulator "
               "counts it (the profile adds its header)",
    "duration_s": "the scene's length, s: frames ready later are not sent",
    "seed": "keys every draw (backoff, fading, errors, Poisson times)",
    "radius_m": "for a profile whose link budget is scaled to a radius: that radius, m "
                "(default 8000)",
    "id": "node id (integer)", "x_m": "position, m", "y_m": "position, m",
    "node": "the sending node's id", "bytes": "body bytes of each frame",
    "at_s": "ready times, s (burst k is every node's k-th)",
    "poisson_per_s": "mean frames per second of a Poisson stream",
    "from_s": "the stream's start, s", "to_s": "the stream's end, s (default duration_s)",
}


def channel_schemas() -> dict[str, Any]:
    """JSON Schemas of a scene (``swarm channel run``'s input) and of its output."""
    scene = Scene.model_json_schema()
    for node in [scene, *scene.get("$defs", {}).values()]:
        for name, prop in node.get("properties", {}).items():
            if name in SCENE_FIELDS:
                prop.setdefault("description", SCENE_FIELDS[name])
    return {"$id": "swarm-channel-v1", "title": "swarm channel run: scene and output",
            "description": "swarm channel run SCENE.json [--json]: 'scene' is the input file's "
                           "schema (extra fields are allowed), 'output' that of the --json "
                           "document (docs/channel.md)",
            "scene": scene, "output": ChannelOutput.model_json_schema()}
