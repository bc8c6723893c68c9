"""The world: scenes (procedural or a user's mesh), the traversable grid and pose graph,
regions and their exits, the renderer, and the observation cache."""
