"""The material card: a calibrated granule model in one JSON file that benches, environments,
the Python API and `zbgym export lammps` load with one argument.

    from zbgym.benches import drop
    drop.run(material="material.json")                       # the card's six parameters and law
    gym.make("zbgym/Roll-v0", material="material.json")      # the card fixes what is not varied
    zbgym bench slip --material material.json

Contents (format "zbgym-material/1"): the granule (material, equivalent diameter, shape, size
spread, adhesion), the wall material, the six contact parameters with one-s.d. uncertainties
(null where a test fixes only a combination), the contact-law choices (normal, damping,
tangential, rolling sub-models) and provenance (zbgym version, data file and its SHA-256,
calibrator, seed, command, per-stage notes). `zbgym calibrate` writes it.
"""
from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

from .dem import ContactLaw, EngineConfig, Material
from .granule import Granule
from .study import GRANULE, PARAMETER_NAMES, SILICONE, STUDY_GRANULE, validate_parameters

FORMAT = "zbgym-material/1"


class MaterialError(ValueError):
    """A material card that cannot be used, with the file and the problem named."""


@dataclass
class MaterialCard:
    parameters: dict  # the six contact parameters
    granule: Granule = STUDY_GRANULE
    wall: Material = SILICONE
    law: ContactLaw = field(default_factory=ContactLaw)
    uncertainty: dict = field(default_factory=dict)  # name -> one s.d. or None
    provenance: dict = field(default_factory=dict)
    name: str = "Sichuan pepper (Zanthoxylum bungeanum) granule"

    def __post_init__(self):
        missing = [n for n in PARAMETER_NAMES if n not in self.parameters]
        if missing:
            raise MaterialError(f"material card lacks the parameters {', '.join(missing)}")
        self.parameters = validate_parameters({n: self.parameters[n] for n in PARAMETER_NAMES})
        if self.wall != SILICONE:
            # The benches' sheets and linings are the study's silicone (zbgym.study.SILICONE).
            raise MaterialError("the benches' wall material is the study's silicone; a card with another wall "
                                f"material ({self.wall}) cannot drive them")

    def engine_config(self, config: EngineConfig | None = None) -> EngineConfig:
        """The caller's engine settings (or the defaults) with the card's contact law."""
        from dataclasses import replace

        return replace(config or EngineConfig(), law=self.law)

    def bench_kwargs(self) -> dict:
        """Keyword arguments of a bench's run() (granule, config) that the card fixes."""
        return {"granule": self.granule, "config": self.engine_config()}

    def to_dict(self) -> dict:
        g = self.granule
        return {
            "format": FORMAT, "name": self.name,
            "granule": {"material": asdict(g.material), "diameter_m": g.diameter, "aspect_ratio": g.aspect_ratio,
                        "spheres": g.spheres, "size_sd": g.size_sd, "work_of_adhesion_J_m2": g.work_of_adhesion},
            "wall": asdict(self.wall),
            "parameters": dict(self.parameters),
            "uncertainty": {n: self.uncertainty.get(n) for n in PARAMETER_NAMES},
            "contact_law": {"normal": self.law.normal, "damping": self.law.damping,
                            "tangential": self.law.tangential, "rolling": self.law.rolling,
                            "coefficients": dict(self.law.coefficients), "clamp_normal": self.law.clamp_normal},
            "provenance": dict(self.provenance),
        }

    def save(self, path) -> Path:
        path = Path(path)
        path.write_text(json.dumps(self.to_dict(), indent=2, default=_plain) + "\n", encoding="utf-8")
        return path


def _plain(x):
    if hasattr(x, "tolist"):
        return x.tolist()
    raise TypeError(f"not JSON: {x!r}")


def from_dict(d: dict, where: str = "material card") -> MaterialCard:
    if not isinstance(d, dict) or d.get("format") != FORMAT:
        raise MaterialError(f"{where}: not a zbgym material card (expected \"format\": \"{FORMAT}\")")
    try:
        gd = d.get("granule", {})
        mat = Material(**gd["material"]) if "material" in gd else GRANULE
        granule = Granule(mat, float(gd.get("diameter_m", STUDY_GRANULE.diameter)),
                          float(gd.get("aspect_ratio", 1.0)), int(gd.get("spheres", 1)),
                          float(gd.get("size_sd", 0.0)), float(gd.get("work_of_adhesion_J_m2", 0.0)))
        wall = Material(**d["wall"]) if "wall" in d else SILICONE
        ld = dict(d.get("contact_law", {}))
        law = ContactLaw(**{k: ld[k] for k in ("normal", "damping", "tangential", "rolling", "coefficients",
                                               "clamp_normal") if k in ld})
        unc = {k: (None if v is None else float(v)) for k, v in d.get("uncertainty", {}).items()}
        if any(v is not None and not (math.isfinite(v) and v >= 0) for v in unc.values()):
            raise ValueError("uncertainties must be finite numbers >= 0 or null")
        return MaterialCard(dict(d.get("parameters", {})), granule, wall, law, unc, dict(d.get("provenance", {})),
                            str(d.get("name", MaterialCard.name)))
    except MaterialError as err:
        raise MaterialError(f"{where}: {err}") from None
    except (KeyError, TypeError, ValueError) as err:
        raise MaterialError(f"{where}: {err}") from None


def load_material(source) -> MaterialCard:
    """A MaterialCard from a card, a dict or the path of a JSON file."""
    if isinstance(source, MaterialCard):
        return source
    if isinstance(source, dict):
        return from_dict(source)
    path = Path(source)
    try:
        d = json.loads(path.read_text(encoding="utf-8"))
    except OSError as err:
        raise MaterialError(f"{path}: {err.strerror}") from None
    except json.JSONDecodeError as err:
        raise MaterialError(f"{path}: not JSON ({err.msg}, line {err.lineno})") from None
    return from_dict(d, str(path))


def apply(material, parameters: dict | None, granule, config):
    """(parameters, granule, config) of a bench run given a card: the card's six parameters
    under the caller's, the card's granule unless the caller gives one, and the caller's
    numerical settings (or the defaults) with the card's contact law."""
    if material is None:
        return parameters, granule, config
    card = load_material(material)
    return {**card.parameters, **(parameters or {})}, granule or card.granule, card.engine_config(config)
