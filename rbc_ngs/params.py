"""Physical parameters of the electric (Table 1) and mechanical (Table 3) models, in SI units.

Both classes are frozen dataclasses validated on construction: a value outside its physical range
raises :class:`ValueError` naming the field and the accepted range.
"""
from __future__ import annotations

import dataclasses
import math

from .canonical import added_field
from .checks import choice, integer, real
from .units import option

BOLTZMANN = 1.380649e-23  # J/K
VACUUM_PERMITTIVITY = 8.8541878128e-12  # F/m


def _check(owner, name: str, **interval) -> None:
    """Check the field `name` of the frozen dataclass `owner` (:func:`rbc_ngs.checks.real`) and
    store it as a float."""
    object.__setattr__(owner, name, real(name, getattr(owner, name), **interval))


@dataclasses.dataclass(frozen=True)
class ElectricalParameters:
    """Electric parameters of cell, medium, membrane and electrodes (Table 1), SI units.

    `electrode_capacitance = math.inf` models ideal electrodes (the potential is imposed).

    The nucleus of a nucleated cell (``[cell] nucleus``; unused without one): nucleoplasm
    `sigma_nucleus`, `eps_nucleus` and the nuclear envelope, a thin imperfect interface of
    admittance `envelope_conductance` + iω `envelope_capacitance`. Defaults: the double-shell fit
    of mouse lymphocytes by Asami, Takahashi & Takashima, Biochim. Biophys. Acta 1010 (1989)
    49–55 (nucleoplasm 13.5 mS/cm and ε = 52; envelope 0.62 µF/cm² and 15 S/cm²).
    """

    sigma_cell: float = option(0.5, "S/m", "σ_cell")                        # σ1
    eps_cell: float = option(60.0, "1", "ε_cell")                           # ε1, relative
    sigma_medium: float = option(0.05, "S/m", "σ_medium")                   # σ2
    eps_medium: float = option(80.0, "1", "ε_medium")                       # ε2, relative
    membrane_capacitance: float = option(10e-3, "F/m^2", "C_m")             # C
    membrane_conductance: float = option(0.0, "S/m^2", "G_m")               # G
    electrode_capacitance: float = option(144e-3, "F/m^2", "C_e")  # Ce (inf: ideal electrode)
    electrode_conductance: float = option(0.0, "S/m^2", "G_e")              # Ge
    frequency: float = option(500e3, "Hz", "frequency")
    sigma_nucleus: float = option(1.35, "S/m", "σ_nucleus", added=True)  # nucleoplasm
    eps_nucleus: float = option(52.0, "1", "ε_nucleus", added=True)  # relative
    envelope_capacitance: float = option(6.2e-3, "F/m^2", "C_env", added=True)  # nuclear envelope
    envelope_conductance: float = option(1.5e5, "S/m^2", "G_env", added=True)

    #: The fields that describe the nucleus (meaningful only in a nucleated cell).
    NUCLEUS_FIELDS = ("sigma_nucleus", "eps_nucleus", "envelope_capacitance",
                      "envelope_conductance")

    def __post_init__(self):
        _check(self, "sigma_cell", low=0.0)
        _check(self, "sigma_medium", low=0.0)
        _check(self, "eps_cell", low=1.0)
        _check(self, "eps_medium", low=1.0)
        _check(self, "membrane_capacitance", low=0.0, low_open=True)
        _check(self, "membrane_conductance", low=0.0)
        _check(self, "electrode_capacitance", low=0.0, low_open=True,
               allow_inf=True)
        _check(self, "electrode_conductance", low=0.0)
        _check(self, "frequency", low=0.0, low_open=True)
        _check(self, "sigma_nucleus", low=0.0)
        _check(self, "eps_nucleus", low=1.0)
        _check(self, "envelope_capacitance", low=0.0)
        _check(self, "envelope_conductance", low=0.0)
        if self.envelope_capacitance == 0.0 and self.envelope_conductance == 0.0:
            raise ValueError("envelope_conductance and envelope_capacitance must not both be 0 "
                             "(an envelope of zero admittance cuts the nucleus off), got 0 and 0")

    @property
    def omega(self) -> float:
        """Circular frequency ω = 2πf (rad/s)."""
        return 2.0 * math.pi * self.frequency

    def complex_conductivity(self, sigma: float, eps: float) -> complex:
        """σ* = σ + iωεεv (S/m), §2.1, of a medium of conductivity σ (S/m) and relative
        permittivity ε at this frequency."""
        return complex(sigma, self.omega * (eps * VACUUM_PERMITTIVITY))

    @property
    def permittivity_cell(self) -> float:
        """Absolute permittivity ε1 εv of the cytoplasm (F/m)."""
        return self.eps_cell * VACUUM_PERMITTIVITY

    @property
    def permittivity_medium(self) -> float:
        """Absolute permittivity ε2 εv of the suspending medium (F/m)."""
        return self.eps_medium * VACUUM_PERMITTIVITY

    @property
    def permittivity_nucleus(self) -> float:
        """Absolute permittivity of the nucleoplasm (F/m)."""
        return self.eps_nucleus * VACUUM_PERMITTIVITY

    @property
    def sigma_star_cell(self) -> complex:
        """σ1* = σ1 + iωε1εv of the cytoplasm (S/m),
        :meth:`~rbc_ngs.params.ElectricalParameters.complex_conductivity`."""
        return self.complex_conductivity(self.sigma_cell, self.eps_cell)

    @property
    def sigma_star_medium(self) -> complex:
        """σ2* = σ2 + iωε2εv of the suspending medium (S/m),
        :meth:`~rbc_ngs.params.ElectricalParameters.complex_conductivity`."""
        return self.complex_conductivity(self.sigma_medium, self.eps_medium)

    @property
    def sigma_star_nucleus(self) -> complex:
        """σ_n* = σ_n + iωε_nεv of the nucleoplasm (S/m),
        :meth:`~rbc_ngs.params.ElectricalParameters.complex_conductivity`."""
        return self.complex_conductivity(self.sigma_nucleus, self.eps_nucleus)

    @property
    def envelope_admittance(self) -> complex:
        """Nuclear-envelope admittance per unit area G_env + iωC_env (S/m²), as §2.1's Y."""
        return complex(self.envelope_conductance, self.omega * self.envelope_capacitance)

    def check_nucleus(self, has_nucleus: bool, where: str) -> None:
        """ValueError if a nucleus field (``NUCLEUS_FIELDS``) differs from its default although
        the cell has no nucleus (`where`: the option that would give it one)."""
        changed = [name for name in self.NUCLEUS_FIELDS
                   if getattr(self, name) != getattr(type(self), name)]
        if changed and not has_nucleus:
            raise ValueError(f"electrical.{changed[0]} must keep its default without a nucleus "
                             f"({where} = 'none'), got {getattr(self, changed[0])!r}")

    @property
    def membrane_admittance(self) -> complex:
        """Membrane admittance per unit area Y = G + iωC (S/m²), §2.1."""
        return complex(self.membrane_conductance, self.omega * self.membrane_capacitance)

    @property
    def electrode_admittance(self) -> complex:
        """Electrode double-layer admittance Ye = Ge + iωCe (S/m²), eq. (15); inf if ideal."""
        if math.isinf(self.electrode_capacitance):
            return complex(math.inf, math.inf)
        return complex(self.electrode_conductance, self.omega * self.electrode_capacitance)

    @property
    def ideal_electrodes(self) -> bool:
        return math.isinf(self.electrode_capacitance)


#: The in-plane membrane laws (:mod:`rbc_ngs.mechanics.laws`), the default first.
MEMBRANE_LAWS = ("microstructural", "neo_hookean", "skalak", "evans")
#: The fields that only the microstructural law reads (the spectrin network and k_surf).
MICROSTRUCTURAL_FIELDS = ("contour_length", "rest_length", "persistence_length", "exponent_q",
                          "temperature", "area_penalty")
#: The laws whose energy has the term (K − µ)/2 (J − 1)² or (K − µ)/8 I₂²: an area stiffness
#: that must be positive, K > µ.
_AREA_ABOVE_SHEAR = ("neo_hookean", "skalak")
#: The spectrin networks (:mod:`rbc_ngs.mechanics.network`), the default first.
NETWORKS = ("regular", "random")
#: The fields that describe a random network (refused with ``network = "regular"``).
NETWORK_FIELDS = ("network_cv", "network_correlation_length", "network_seed")

_KT296 = BOLTZMANN * 296.0
_L0 = 75.5e-9
_A0 = _L0**2 * math.sqrt(3.0) / 4.0
_V0_TABLE3 = 75.3e-18


@dataclasses.dataclass(frozen=True)
class MembraneParameters:
    """Spectrin-network and lipid-bilayer parameters (Table 3), SI units.

    Defaults are Table 3 at T = 296 K: k_c = 48.9 k_BT, k_g = −4/3 k_c, β a0 k_surf = 263.3 with
    a0 = L0²√3/4, β V0 k_vol = 1.34e8 with V0 = 75.3 µm³. The moduli are stored as numbers (J, N/m,
    Pa); changing `temperature` does not rescale them.

    `spontaneous_curvature` is J0 of eq. (34): ``"reference"`` (the reference configuration's total
    curvature, element by element, so the undeformed cell is stress-free) or a number in 1/m.

    `shear_viscosity` and `dilatational_viscosity` are the surface viscosities of the in-plane
    Kelvin–Voigt law (:mod:`rbc_ngs.mechanics.viscosity`); 0 (the default) is the elastic
    membrane of the paper. They act only in time-dependent runs (``[loading]``).

    `law` is the in-plane law (:data:`MEMBRANE_LAWS`, :mod:`rbc_ngs.mechanics.laws`): the
    microstructural spectrin network of eqs. (21)–(33) (the default, from the fields above) or a
    phenomenological law (neo-Hookean, Skalak, Evans) of the small-strain shear modulus
    `shear_modulus` µ and the total small-strain area modulus `area_modulus` K (N/m), both
    required for those laws and refused for the microstructural one (its moduli follow from the
    network, :func:`rbc_ngs.mechanics.laws.dispatch.small_strain_moduli`). Bending, the volume penalty and
    the viscosities combine with every law.

    `network` (:data:`NETWORKS`): ``"regular"`` (the default: every element has the network
    above) or ``"random"`` (:mod:`rbc_ngs.mechanics.network`): the link contour length varies
    over the membrane, a shifted log-normal of mean `contour_length` and coefficient of variation
    `network_cv`, correlated over `network_correlation_length` (m), drawn with `network_seed`
    (both `network_cv` and the length required; microstructural law only). A random network has
    no mirror symmetry: it needs the full membrane.
    """

    contour_length: float = option(166.1e-9, "m", "L_max")
    rest_length: float = option(_L0, "m", "L_0")
    persistence_length: float = option(18.7e-9, "m", "p")
    exponent_q: float = option(1.0, "1", "q")
    temperature: float = option(296.0, "K", "T")
    bending_modulus: float = option(48.9 * _KT296, "J", "k_c")
    gaussian_modulus: float = option(-4.0 / 3.0 * 48.9 * _KT296, "J", "k_g")
    area_penalty: float = option(263.3 * _KT296 / _A0, "N/m", "k_surf")
    volume_penalty: float = option(1.34e8 * _KT296 / _V0_TABLE3, "Pa", "k_vol")
    spontaneous_curvature: float | str = option("reference", "1/m", "J_0")  # or "reference"
    shear_viscosity: float = option(0.0, "N s/m", "η_s")           # in-plane, Kelvin–Voigt
    dilatational_viscosity: float = option(0.0, "N s/m", "κ_s")
    law: str = added_field("microstructural")                      # MEMBRANE_LAWS
    shear_modulus: float | None = option(None, "N/m", "µ", added=True)  # phenomenological laws
    area_modulus: float | None = option(None, "N/m", "K", added=True)
    network: str = added_field("regular")                          # NETWORKS
    network_cv: float | None = option(None, "1", "CV of L_max", added=True)
    network_correlation_length: float | None = option(None, "m", "network correlation length",
                                                       added=True)
    network_seed: int = option(0, "1", "network seed", added=True)

    def __post_init__(self):
        for name in ("contour_length", "rest_length", "persistence_length", "exponent_q",
                     "temperature", "bending_modulus", "area_penalty", "volume_penalty"):
            _check(self, name, low=0.0, low_open=True)
        _check(self, "gaussian_modulus")
        _check(self, "shear_viscosity", low=0.0)
        _check(self, "dilatational_viscosity", low=0.0)
        x0 = float(self.rest_length) / float(self.contour_length)
        if not 0.0 < x0 < 1.0:
            raise ValueError(f"rest_length / contour_length (x0) must lie in (0, 1), got {x0:g}")
        if isinstance(self.spontaneous_curvature, str):
            if self.spontaneous_curvature != "reference":
                raise ValueError("spontaneous_curvature must be 'reference' or a number in 1/m, "
                                 f"got {self.spontaneous_curvature!r}")
        else:
            _check(self, "spontaneous_curvature")
        _check_law(self)
        _check_network(self)

    @property
    def kT(self) -> float:
        """Thermal energy k_B T (J)."""
        return BOLTZMANN * self.temperature

    @property
    def x0(self) -> float:
        """Dimensionless rest length x0 = L0 / L_max, eq. (23)."""
        return self.rest_length / self.contour_length

    @property
    def plaquette_area(self) -> float:
        """Area a0 = L0²√3/4 of an undeformed lattice triangle (Table 3)."""
        return self.rest_length**2 * math.sqrt(3.0) / 4.0


def _check_law(owner: MembraneParameters) -> None:
    """The law and its moduli (class docstring): a registered law; µ and K given, positive and,
    for the laws of :data:`_AREA_ABOVE_SHEAR`, K > µ; neither given for the microstructural law."""
    choice("law", owner.law, MEMBRANE_LAWS)
    names = ("shear_modulus", "area_modulus")
    if owner.law == "microstructural":
        for name in names:
            if getattr(owner, name) is not None:
                raise ValueError(f"{name} is a parameter of the phenomenological laws "
                                 f"({', '.join(MEMBRANE_LAWS[1:])}), not of law = microstructural "
                                 "(its moduli follow from the network: persistence_length, "
                                 f"area_penalty), got {getattr(owner, name)!r}")
        return
    for name in names:
        if getattr(owner, name) is None:
            raise ValueError(f"{name} (N/m) is required with law = {owner.law}")
        _check(owner, name, low=0.0, low_open=True)
    if owner.law in _AREA_ABOVE_SHEAR and not owner.area_modulus > owner.shear_modulus:
        raise ValueError(f"area_modulus must exceed shear_modulus with law = {owner.law} (its "
                         f"(K − µ) term is an area stiffness), got K = {owner.area_modulus:g} "
                         f"≤ µ = {owner.shear_modulus:g}")


def _check_network(owner: MembraneParameters) -> None:
    """The network and its fields (class docstring): a known network; with ``"regular"`` the
    fields of :data:`NETWORK_FIELDS` at their defaults; with ``"random"`` the microstructural law,
    ``network_cv`` ≥ 0, a positive correlation length and an integer seed ≥ 0."""
    choice("network", owner.network, NETWORKS)
    if owner.network == "regular":
        for name in NETWORK_FIELDS:
            if getattr(owner, name) != getattr(type(owner), name):
                raise ValueError(f"membrane.{name} is an option of network = 'random', not of "
                                 f"network = 'regular', got {getattr(owner, name)!r}")
        return
    if owner.law != "microstructural":
        raise ValueError("network = 'random' varies the spectrin network of law = "
                         f"'microstructural', got law = {owner.law!r}")
    for name in ("network_cv", "network_correlation_length"):
        if getattr(owner, name) is None:
            raise ValueError(f"membrane.{name} is required with network = 'random'")
    _check(owner, "network_cv", low=0.0)
    _check(owner, "network_correlation_length", low=0.0, low_open=True)
    object.__setattr__(owner, "network_seed", integer("network_seed", owner.network_seed, 0))


def electrical_at(frequency, electrical, default: ElectricalParameters) -> ElectricalParameters:
    """The electrical parameters of an experiment whose option `frequency` is an alias of
    ``electrical.frequency``: `electrical` (None: `default`) at `frequency` (None: its own).
    Both given and different → ValueError."""
    if electrical is None:
        electrical = default
        if frequency is None:
            return electrical
        return dataclasses.replace(electrical, frequency=real("frequency", frequency, 0.0,
                                                              low_open=True))
    if not isinstance(electrical, ElectricalParameters):
        raise ValueError(f"electrical must be ElectricalParameters, got {electrical!r}")
    if frequency is not None and real("frequency", frequency, 0.0, low_open=True) \
            != electrical.frequency:
        raise ValueError(f"frequency = {frequency!r} and electrical.frequency = "
                         f"{electrical.frequency!r} differ (frequency is an alias of "
                         "electrical.frequency): give one of them")
    return electrical
