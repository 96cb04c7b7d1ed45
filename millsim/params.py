"""Physical parameters of a finishing train, in SI, as frozen dataclasses of per-stand and per-looper arrays.

Stand ``i`` (0-based here, F1 = 0) rolls the strip from the exit gauge of stand ``i-1`` (the transfer bar
for F1) to ``exit_thickness_m[i]``. Looper ``j`` sits between stands ``j`` and ``j+1``, so a mill of ``n``
stands has ``n-1`` loopers. The schedule module builds these from files; nothing here reads files.
"""

from dataclasses import dataclass, replace

import numpy as np

from millsim.errors import UnknownLooper

GRAVITY_M_S2 = 9.8  # the paper's Table 2 value


@dataclass(frozen=True)
class StripParams:
    entry_thickness_m: float
    width_m: float
    youngs_modulus_pa: float
    density_kg_m3: float


@dataclass(frozen=True)
class StandParams:
    """Per-stand arrays, one entry per stand."""

    names: tuple[str, ...]
    exit_thickness_m: np.ndarray
    work_roll_radius_m: np.ndarray
    deformation_resistance_pa: np.ndarray
    asr_time_constant_s: np.ndarray
    max_roll_speed_m_s: np.ndarray


@dataclass(frozen=True)
class LooperParams:
    """Per-looper arrays, one entry per looper (Figure 1 of the paper gives the geometry)."""

    arm_length_m: np.ndarray  # R_l
    roll_radius_m: np.ndarray  # R_r
    pivot_depth_m: np.ndarray  # H_1: pass line to looper pivot
    upstream_distance_m: np.ndarray  # L_1: upstream stand to pivot
    downstream_distance_m: np.ndarray  # L_4 (= L_2): pivot to downstream stand
    mass_kg: np.ndarray  # M_L
    cog_distance_m: np.ndarray  # R_G
    inertia_kg_m2: np.ndarray  # J
    atr_time_constant_s: np.ndarray
    theta_ref_rad: np.ndarray
    sigma_ref_pa: np.ndarray
    theta_min_rad: np.ndarray
    theta_max_rad: np.ndarray

    @property
    def span_m(self) -> np.ndarray:
        """Interstand distance L = L_1 + L_4."""
        return self.upstream_distance_m + self.downstream_distance_m


@dataclass(frozen=True)
class MillParams:
    """A whole finishing train (or a segment of one) ready for the physics."""

    strip: StripParams
    stands: StandParams
    loopers: LooperParams
    exit_speed_m_s: float  # strip speed leaving the last stand (the master stand)
    entry_tension_pa: float = 0.0
    exit_tension_pa: float = 0.0
    first_looper: int = 1  # number of loopers[0] in the full mill, for names in reports
    gravity_m_s2: float = GRAVITY_M_S2

    @property
    def n_stands(self) -> int:
        return len(self.stands.names)

    @property
    def n_loopers(self) -> int:
        return self.n_stands - 1

    @property
    def looper_numbers(self) -> tuple[int, ...]:
        return tuple(range(self.first_looper, self.first_looper + self.n_loopers))

    def looper_index(self, number: int, field: str = "looper") -> int:
        """Index of looper ``number`` in the per-looper arrays; ``UnknownLooper`` naming ``field`` if this mill
        has no such looper."""
        numbers = self.looper_numbers
        if number not in numbers:
            raise UnknownLooper(f"{field}: {number} is not a looper of this mill ({numbers[0]}..{numbers[-1]})")
        return number - self.first_looper

    def with_loopers(self, **changes) -> "MillParams":
        """A copy with some looper arrays replaced (setpoint changes, for instance)."""
        return replace(self, loopers=replace(self.loopers, **changes))

    def with_stands(self, **changes) -> "MillParams":
        """A copy with some stand arrays replaced."""
        return replace(self, stands=replace(self.stands, **changes))


def entry_thickness_per_stand(p: MillParams) -> np.ndarray:
    """Entry gauge of every stand: the transfer bar for the first, the previous exit gauge after."""
    return np.concatenate(([p.strip.entry_thickness_m], p.stands.exit_thickness_m[:-1]))
