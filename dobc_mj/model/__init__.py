"""What is simulated: the structure (M, C, K, Bω) and its perturbations, ground motions and the shipped
records, the exosystem of the exogenous disturbance ω0. Numpy and scipy only."""

from dobc_mj.model.disturbance import Exosystem, paper_exosystem
from dobc_mj.model.ground_motion import GroundMotion, list_records, load_record
from dobc_mj.model.structure import Structure, paper_building, shear_building
from dobc_mj.model.units import G

__all__ = ["Structure", "paper_building", "shear_building", "GroundMotion", "load_record", "list_records",
           "Exosystem", "paper_exosystem", "G"]  # fmt: skip
