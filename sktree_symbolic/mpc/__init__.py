from .system import NonlinearSystem
from .controller import NonlinearMPC, MPCResult, MPCSolveError
from .cases import CaseStudy, isothermal_cstr
from .data import MPCDataset, generate_dataset, grid_states, uniform_states, latin_hypercube_states
from .simulate import ClosedLoopResult, simulate_closed_loop
