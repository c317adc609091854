"""Every command but `batch` registered on the typer app (each command module registers its own).

`batch` runs these commands on each scene, so it imports this module, and `_main` imports both.
"""

from . import collide as _collide  # noqa: F401
from . import compress as _compress  # noqa: F401
from . import edit as _edit  # noqa: F401
from . import fit as _fit  # noqa: F401
from . import latent as _latent  # noqa: F401
from . import lod as _lod  # noqa: F401
from . import scene as _scene  # noqa: F401
from . import segment as _segment  # noqa: F401
from . import vae as _vae  # noqa: F401
from . import view as _view  # noqa: F401
