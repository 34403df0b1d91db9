"""Where heads come from: the shipped heads' registry and the resolution of a head name, folder or Hub repo to a
folder."""

from rewarding_dino_gym._deprecated import forward_names

# the 0.1 module hub.py's names (resolve_head, head_repo, ...), for one release
__getattr__ = forward_names(__name__)
