"""Walking: footstep plans, their zero-moment-point references and a dynamically
consistent centre of mass (the cart-table model under preview control)."""

from .footsteps import Footsteps as Footsteps
from .preview import PreviewCOM as PreviewCOM
from .preview import preview_com as preview_com
