"""Demo helpers (Blender side, not shipped in the extension): an embedded default character, the paper's three
source animations (Bow, Twist, Twitch) and matplotlib pictures of them (contact sheets and curve plots)."""
