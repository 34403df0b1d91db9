"""Where heads come from: the shipped heads' registry and the resolution of a head name, folder or Hub repo to a
folder."""
