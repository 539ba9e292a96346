"""The dashboard's widgets, one per module."""

from ._archive import ArchiveMap
from ._curves import FitnessCurves
from ._details import CellDetails
from ._front import FrontPlot
from ._grid import PopulationGrid
from ._population_list import PopulationList
from ._summary import Summary
from ._workers import WorkersTable

__all__ = ["ArchiveMap", "CellDetails", "FitnessCurves", "FrontPlot", "PopulationGrid", "PopulationList", "Summary", "WorkersTable"]
