"""Route directions from the building: the walk, its decision points, the landmarks, the words."""
