"""dem_drum: DEM of glass beads in a horizontal, completely water-filled rotating tube.

Reproduces and extends Breu, Kruelle & Rehberg, "Pattern formation in a rotating aqueous
suspension", Europhys. Lett. 62, 491 (2003) (the seed).  SI units throughout.  Nothing here calls ``ti.init`` at import.
"""

__version__ = "0.1.0"

from .config import Config, ConfigError, load_config  # noqa: E402,F401
from .errors import DemDrumError, InputError, UnstableError  # noqa: E402,F401
from .analysis import (  # noqa: E402,F401
    a_rms,
    axial_profile,
    critical_frequency_from_growth,
    dominant_wavenumber,
    end_accumulation_index,
    fit_growth_rate,
    mode_amplitude,
    power_spectrum,
    ring_count_and_spacing,
    transmitted_intensity,
)

__all__ = ["Config", "ConfigError", "load_config", "DemDrumError", "InputError", "UnstableError", "__version__",
            "a_rms", "axial_profile", "critical_frequency_from_growth", "dominant_wavenumber",
            "end_accumulation_index", "fit_growth_rate", "mode_amplitude", "power_spectrum",
            "ring_count_and_spacing", "transmitted_intensity"]

# Brenner's factor and the single-particle model import numba: loaded on first use (PEP 562)
_LAZY = {
    "brenner_factor": "dem_drum.brenner",
    "brenner_series": "dem_drum.brenner",
    "single_particle": "dem_drum.single_particle",
    "critical_frequency": "dem_drum.single_particle",
    "detachment_angle": "dem_drum.single_particle",
    "d_max": "dem_drum.single_particle",
    "flight": "dem_drum.single_particle",
    "params_from_config": "dem_drum.single_particle",
}
__all__ += list(_LAZY)


def __getattr__(name):
    mod = _LAZY.get(name)
    if mod is None:
        raise AttributeError(f"module 'dem_drum' has no attribute {name!r}")
    import importlib

    m = importlib.import_module(mod)
    return m if name == "single_particle" else getattr(m, name)
