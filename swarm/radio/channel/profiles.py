"""Radio profiles: what one radio is, as a document users copy and edit
(docs/channel.md, "Profiles"). The shipped ones are JSON files in
``swarm/radio/profiles/``; :func:`load_profile` takes a name, a document or a profile.

A profile describes the PHY (OFDM or LoRa, its airtime), the MAC (CSMA/CA or ALOHA), the
link budget (power, gains, path loss, shadowing, fading, noise), reception (sensitivity,
preamble detection, error model, capture) and bursts (a Gilbert-Elliott chain). The
``ideal`` kind is the emulator's disc (``swarm.radio.model``): no airtime at all.
"""

from __future__ import annotations

import json
import math
from functools import cache
from importlib import resources
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from swarm.radio.channel import airtime
from swarm.radio.channel.link import LORA_SENSITIVITY_DBM, LORA_SNR_FLOOR_DB

Finite = Annotated[float, Field(allow_inf_nan=False)]
#: the default interference cut (docs/channel.md, "Locality"): a frame whose mean power at a
#: station (path loss and shadowing, before fading) is more than this many dB below the
#: sensitivity is neither received nor interference there, however much fading lifts it
INTERFERENCE_MARGIN_DB = 3.0
Positive = Annotated[float, Field(gt=0, allow_inf_nan=False)]
NonNegative = Annotated[float, Field(ge=0, allow_inf_nan=False)]


class _Part(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class PathLoss(_Part):
    """Log-distance path loss: ``reference_loss_db + 10 exponent log10(d / 1 m)``."""

    exponent: Annotated[float, Field(gt=0, le=10, allow_inf_nan=False)] = 3.0
    reference_loss_db: Finite = 46.6777


class Shadowing(_Part):
    """Log-normal shadowing: ``N(0, sigma_db)`` dB per unordered pair and epoch, clipped
    at ``clip_sigma`` standard deviations (so a sender's reach is finite)."""

    sigma_db: NonNegative = 0.0
    clip_sigma: Annotated[float, Field(gt=0, le=6, allow_inf_nan=False)] = 3.0


class Fading(_Part):
    """Per-frame fading of the received power: ``none``, ``rayleigh`` (Nakagami m = 1) or
    ``nakagami`` with shape ``m``; the gain is clipped at its 1 - 1e-4 quantile."""

    model: Literal["none", "rayleigh", "nakagami"] = "none"
    m: Annotated[float, Field(ge=0.5, le=20, allow_inf_nan=False)] = 1.0

    @property
    def shape(self) -> float | None:
        if self.model == "none":
            return None
        return 1.0 if self.model == "rayleigh" else self.m


class PreambleDetection(_Part):
    """A frame is acquired only if its power reaches ``min_rssi_dbm`` and its SINR over
    the detection window reaches ``threshold_db`` (ns-3's
    ``ThresholdPreambleDetectionModel``)."""

    threshold_db: Finite = 4.0
    min_rssi_dbm: Finite = -82.0
    window_us: Annotated[float, Field(ge=0, le=1e6, allow_inf_nan=False)] = 4.0


class Capture(_Part):
    """Capture: a frame stronger by ``margin_db`` than the one being acquired takes the
    receiver over, if it arrives within ``window_us`` of that one's start (ns-3's
    ``SimpleFrameCaptureModel``). For LoRa, ``margin_db`` is the co-spreading-factor
    isolation a frame needs over the energy of its interferers."""

    margin_db: Finite = 5.0
    window_us: Annotated[float, Field(ge=0, le=1e7, allow_inf_nan=False)] = 16.0


class Csma(_Part):
    """802.11 DCF for broadcast frames: no ACK and no retry, so the contention window
    stays ``cw_min``; a new backoff follows every transmission."""

    slot_us: Positive = 9.0
    sifs_us: Positive = 16.0
    aifsn: Annotated[int, Field(ge=1, le=15)] = 2
    cw_min: Annotated[int, Field(ge=0, le=1023)] = 15
    cca_dbm: Finite = -82.0
    eifs: bool = True
    queue_frames: Annotated[int, Field(ge=1, le=100000)] = 500
    queue_delay_s: Annotated[float, Field(gt=0, le=3600, allow_inf_nan=False)] = 0.5

    @property
    def difs_s(self) -> float:
        return (self.sifs_us + self.aifsn * self.slot_us) * 1e-6


class Aloha(_Part):
    """ALOHA: a frame goes out when it is ready (after the sender's previous frame); with
    ``duty_cycle`` < 1, after each frame of airtime T the sender stays silent for
    ``T (1 / duty_cycle - 1)``."""

    duty_cycle: Annotated[float, Field(gt=0, le=1, allow_inf_nan=False)] = 1.0


class Bursts(_Part):
    """A Gilbert-Elliott chain per directed link: Good and Bad states, ``p`` = P(G -> B)
    and ``r`` = P(B -> G) per ``step_s`` of time, ``k`` = P(delivered | G), ``h`` =
    P(delivered | B). Give (p, r[, k, h]) or (mean_loss, mean_burst)."""

    p: Annotated[float, Field(ge=0, le=1, allow_inf_nan=False)] | None = None
    r: Annotated[float, Field(gt=0, le=1, allow_inf_nan=False)] | None = None
    k: Annotated[float, Field(ge=0, le=1, allow_inf_nan=False)] = 1.0
    h: Annotated[float, Field(ge=0, le=1, allow_inf_nan=False)] = 0.0
    mean_loss: Annotated[float, Field(ge=0, lt=1, allow_inf_nan=False)] | None = None
    mean_burst: Annotated[float, Field(ge=1, allow_inf_nan=False)] | None = None
    step_s: Positive = 0.01

    @model_validator(mode="after")
    def _one_way(self) -> Bursts:
        by_pr = self.p is not None or self.r is not None
        by_loss = self.mean_loss is not None or self.mean_burst is not None
        if by_pr == by_loss:
            raise ValueError("bursts: give either p and r (with k, h) or mean_loss and "
                             "mean_burst")
        if by_pr and (self.p is None or self.r is None):
            raise ValueError("bursts: p and r go together")
        if by_loss and (self.mean_loss is None or self.mean_burst is None):
            raise ValueError("bursts: mean_loss and mean_burst go together")
        p, r = self.chain
        if p + r >= 1.0:
            raise ValueError(f"bursts: p + r must be below 1 per step, got {p + r:g}")
        return self

    @property
    def chain(self) -> tuple[float, float]:
        """(p, r) per step, from either form (Gilbert case for mean loss and burst)."""
        if self.p is not None and self.r is not None:
            return self.p, self.r
        assert self.mean_loss is not None and self.mean_burst is not None
        r = 1.0 / self.mean_burst
        return r * self.mean_loss / (1.0 - self.mean_loss), r

    @property
    def loss_good_bad(self) -> tuple[float, float]:
        if self.p is not None:
            return 1.0 - self.k, 1.0 - self.h
        return 0.0, 1.0


class RadioProfile(BaseModel):
    """One radio. Units are in the field names (``_dbm``, ``_db``, ``_hz``, ``_us``,
    ``_s``, ``_bytes``); ``swarm schema radio`` describes every field."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    name: Annotated[str, Field(min_length=1, max_length=64)]
    kind: Literal["ideal", "ofdm", "lora"]
    description: str = ""
    # ---- PHY
    bandwidth_hz: Positive = 20e6
    rate_mbps: Positive = 6.0
    erp: bool = False
    sf: Annotated[int, Field(ge=6, le=12)] = 7
    coding_rate: Annotated[int, Field(ge=1, le=4)] = 1
    preamble_symbols: Annotated[int, Field(ge=6, le=65535)] = 8
    explicit_header: bool = True
    crc: bool = True
    low_data_rate: bool | None = None
    header_bytes: Annotated[int, Field(ge=0, le=65535)] = 0
    security_bytes: Annotated[int, Field(ge=0, le=65535)] = 0
    # ---- link budget
    link_budget: Literal["radius", "absolute"] = "radius"
    tx_power_dbm: Finite = 16.0206
    tx_gain_db: Finite = 0.0
    rx_gain_db: Finite = 0.0
    path_loss: PathLoss = PathLoss()
    shadowing: Shadowing = Shadowing()
    fading: Fading = Fading()
    noise_figure_db: NonNegative = 7.0
    # ---- reception
    rx_sensitivity_dbm: Finite | None = None
    preamble_detection: PreambleDetection | None = None
    error_model: Literal["nist", "lora"] = "nist"
    snr_floor_db: Finite | None = None
    capture: Capture | None = None
    interference_margin_db: Annotated[float, Field(ge=0, le=60, allow_inf_nan=False)] | None = \
        INTERFERENCE_MARGIN_DB
    # ---- MAC
    mac: Literal["csma", "aloha", "none"] = "csma"
    csma: Csma = Csma()
    aloha: Aloha = Aloha()
    # ---- bursts and jitter
    bursts: Bursts | None = None
    broadcast_jitter_s: NonNegative = 0.0

    @model_validator(mode="after")
    def _consistent(self) -> RadioProfile:
        if self.kind == "ofdm":
            mhz = self.bandwidth_hz / 1e6
            if mhz not in (20.0, 10.0, 5.0):
                raise ValueError(f"bandwidth_hz: an OFDM channel is 20, 10 or 5 MHz wide, "
                                 f"got {self.bandwidth_hz:g}")
            airtime.ofdm_rate_key(self.rate_mbps, int(mhz))
            if self.error_model != "nist":
                raise ValueError("error_model: OFDM profiles use the 'nist' model")
            if self.mac == "none":
                raise ValueError("mac: an OFDM profile uses 'csma' or 'aloha'")
        elif self.kind == "lora":
            if self.bandwidth_hz not in (125e3, 250e3, 500e3):
                raise ValueError(f"bandwidth_hz: a LoRa channel is 125, 250 or 500 kHz wide, "
                                 f"got {self.bandwidth_hz:g}")
            if self.error_model != "lora":
                raise ValueError("error_model: LoRa profiles use the 'lora' model")
            if self.mac == "csma":
                raise ValueError("mac: LoRa devices do not sense the carrier; use 'aloha'")
            if self.mac == "none":
                raise ValueError("mac: a LoRa profile uses 'aloha'")
        return self

    # ------------------------------------------------------------ derived figures
    @property
    def width_mhz(self) -> int:
        return round(self.bandwidth_hz / 1e6)

    def frame_bytes(self, body_bytes: Any) -> Any:
        """Bytes on the air for a body of ``body_bytes``: header and security added."""
        return body_bytes + self.header_bytes + self.security_bytes

    def airtime_s(self, body_bytes: Any) -> Any:
        """Seconds on the air of frames whose bodies have ``body_bytes`` bytes."""
        if self.kind == "ideal":
            raise ValueError("the ideal radio has no airtime")
        n = self.frame_bytes(body_bytes)
        if self.kind == "ofdm":
            return airtime.ofdm_airtime_s(n, self.rate_mbps, self.width_mhz, self.erp)
        return airtime.lora_airtime_s(n, self.sf, self.bandwidth_hz, self.coding_rate,
                                      self.preamble_symbols, self.explicit_header, self.crc,
                                      self.low_data_rate)

    @property
    def sensitivity_dbm(self) -> float:
        """Weaker signals are not received and do not even count as interference."""
        if self.rx_sensitivity_dbm is not None:
            return self.rx_sensitivity_dbm
        if self.kind == "lora":
            return LORA_SENSITIVITY_DBM[self.sf] + 10.0 * math.log10(self.bandwidth_hz / 125e3)
        return -101.0 + 10.0 * math.log10(self.bandwidth_hz / 20e6)

    @property
    def lora_floor_db(self) -> float:
        if self.snr_floor_db is not None:
            return self.snr_floor_db
        return LORA_SNR_FLOOR_DB.get(self.sf, -5.0)


def _one_line(err: ValidationError, where: str) -> str:
    first = err.errors()[0]
    loc = ".".join(str(p) for p in first["loc"])
    msg = first["msg"].removeprefix("Value error, ")
    extra = f" (and {err.error_count() - 1} more)" if err.error_count() > 1 else ""
    field = f"{loc}: " if loc and not msg.startswith(loc.split(".")[0]) else ""
    return f"{where}{field}{msg}{extra}"


def parse_profile(doc: dict[str, Any], where: str = "") -> RadioProfile:
    """A profile from a document; a ValueError naming the field on bad input."""
    if not isinstance(doc, dict):
        raise ValueError(f"{where}a radio profile is a JSON object, got {type(doc).__name__}")
    try:
        return RadioProfile.model_validate(doc)
    except ValidationError as err:
        raise ValueError(_one_line(err, where)) from None


def _profiles_dir() -> Any:
    return resources.files("swarm.radio") / "profiles"


@cache
def _shipped() -> dict[str, RadioProfile]:
    out = {}
    for entry in sorted(_profiles_dir().iterdir(), key=lambda e: e.name):
        if entry.name.endswith(".json"):
            doc = json.loads(entry.read_text(encoding="utf-8"))
            prof = parse_profile(doc, f"{entry.name}: ")
            out[prof.name] = prof
    return out


def profile_names() -> list[str]:
    """The shipped profiles' names, sorted."""
    return sorted(_shipped())


def shipped_document(name: str) -> dict[str, Any]:
    """A shipped profile's JSON document, as the file has it (to copy and edit)."""
    path = _profiles_dir() / f"{name}.json"
    if name not in _shipped():
        raise ValueError(f"unknown radio profile {name!r} (one of {', '.join(profile_names())})")
    return dict(json.loads(path.read_text(encoding="utf-8")))


def load_profile(spec: str | dict[str, Any] | RadioProfile) -> RadioProfile:
    """A profile from a shipped name, a document or a profile; ValueError naming the field
    (or the unknown name) on bad input."""
    if isinstance(spec, RadioProfile):
        return spec
    if isinstance(spec, str):
        prof = _shipped().get(spec)
        if prof is None:
            raise ValueError(f"unknown radio profile {spec!r} (one of "
                             f"{', '.join(profile_names())}; or give a profile document)")
        return prof
    return parse_profile(spec)


#: what every profile field means, with its unit (docs/channel.md lists the same)
PROFILE_FIELDS = {
    "name": "the profile's name",
    "kind": "ideal (the emulator's disc, no airtime), ofdm (802.11a/g/p) or lora",
    "description": "what the profile stands for",
    "bandwidth_hz": "channel width, Hz: 20e6, 10e6 or 5e6 for OFDM; 125e3, 250e3 or 500e3 "
                    "for LoRa",
    "rate_mbps": "OFDM data rate at this width, Mbps (6 Mbps at 20 MHz is 3 at 10 and 1.5 at "
                 "5)",
    "erp": "802.11g's ERP-OFDM at 2.4 GHz: 6 us signal extension on every frame",
    "sf": "LoRa spreading factor, 6..12",
    "coding_rate": "LoRa coding rate 4/(4+coding_rate), 1..4",
    "preamble_symbols": "LoRa preamble symbols",
    "explicit_header": "LoRa explicit header", "crc": "LoRa payload CRC",
    "low_data_rate": "LoRa low-data-rate optimisation (null: on when a symbol lasts > 16 ms)",
    "header_bytes": "bytes of headers added to every body on the air (MAC, LLC, FCS, ...)",
    "security_bytes": "bytes of security overhead added to every body (IV, MIC, ...)",
    "link_budget": "radius: tx_power_dbm is set so that a 27 B frame between two nodes alone "
                   "arrives half the time at the sender's Radius; absolute: as given",
    "tx_power_dbm": "transmit power, dBm (with link_budget radius: replaced by the scaling)",
    "tx_gain_db": "transmit antenna gain, dB", "rx_gain_db": "receive antenna gain, dB",
    "path_loss": "log-distance path loss: exponent, reference_loss_db at 1 m (dB)",
    "exponent": "path-loss exponent n",
    "reference_loss_db": "path loss at the 1 m reference distance, dB",
    "shadowing": "log-normal shadowing: sigma_db (dB), clip_sigma (clipped at that many sigma); "
                 "per unordered pair and epoch",
    "sigma_db": "standard deviation of the shadowing, dB",
    "clip_sigma": "shadowing is clipped at +-clip_sigma standard deviations",
    "fading": "per-frame fading of the received power: model none, rayleigh or nakagami (m)",
    "model": "none, rayleigh or nakagami",
    "m": "Nakagami shape (1 is Rayleigh)",
    "noise_figure_db": "receiver noise figure, dB: noise = NF k T B",
    "rx_sensitivity_dbm": "weaker signals are neither received nor counted as interference, "
                          "dBm (null: -101 dBm at 20 MHz scaled to the width; LoRa: the SF's "
                          "sensitivity)",
    "preamble_detection": "acquire a frame only if its power reaches min_rssi_dbm and its SINR "
                          "threshold_db within window_us (null: every frame above the "
                          "sensitivity)",
    "threshold_db": "preamble detection SINR threshold, dB",
    "min_rssi_dbm": "preamble detection minimum received power, dBm",
    "window_us": "preamble detection window, us (the strongest arrival within it wins)",
    "error_model": "nist (OFDM, NIST curves with ns-3's chunk rule) or lora (per-SF SNR floor)",
    "snr_floor_db": "LoRa demodulation floor, dB (null: the SF's, -7.5 at SF7 to -20 at SF12)",
    "interference_margin_db": "a frame whose mean power at a station (path loss and shadowing, "
                              "before fading) is more than this below rx_sensitivity_dbm is "
                              "neither received nor interference there, dB (null: only the "
                              "fading clip bounds it, exact)",
    "capture": "null: no capture; else margin_db and window_us (OFDM: a stronger frame takes "
               "the receiver over; LoRa: the energy ratio a frame needs over its interferers)",
    "margin_db": "capture margin, dB",
    "mac": "csma (802.11 DCF) or aloha",
    "csma": "DCF: slot_us, sifs_us, aifsn (DIFS = SIFS + aifsn slots), cw_min, cca_dbm, eifs, "
            "queue_frames, queue_delay_s",
    "slot_us": "slot time, us", "sifs_us": "SIFS, us", "aifsn": "slots of AIFS after SIFS",
    "cw_min": "contention window (backoff drawn in [0, cw_min] slots; broadcast never doubles it)",
    "cca_dbm": "a frame whose power at a sender reaches this makes its medium busy, dBm",
    "eifs": "wait EIFS instead of DIFS after a reception that failed",
    "queue_frames": "frames a sender's queue holds (more are dropped, cause 5)",
    "queue_delay_s": "a frame queued longer than this is dropped, s",
    "aloha": "ALOHA: duty_cycle (after a frame of airtime T, silent for T (1/duty - 1))",
    "duty_cycle": "largest share of time a sender may be on the air, 0..1",
    "bursts": "Gilbert-Elliott chain per link: (p, r, k, h) or (mean_loss, mean_burst), per "
              "step_s; null: none",
    "p": "P(Good -> Bad) per step", "r": "P(Bad -> Good) per step",
    "k": "P(delivered | Good)", "h": "P(delivered | Bad)",
    "mean_loss": "stationary loss (Gilbert: k = 1, h = 0)", "mean_burst": "mean burst, steps",
    "step_s": "the time one step stands for, s",
    "broadcast_jitter_s": "the swarm's phases delay each frame by a keyed U[0, this) s "
                          "(RFC 5148 jitter)",
}


def profile_schema() -> dict[str, Any]:
    """JSON Schema of a radio profile document, every field described."""
    schema = RadioProfile.model_json_schema()
    for node in [schema, *schema.get("$defs", {}).values()]:
        for name, prop in node.get("properties", {}).items():
            if name in PROFILE_FIELDS:
                prop.setdefault("description", PROFILE_FIELDS[name])
    return schema
