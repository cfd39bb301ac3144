"""The simulated visitor's side of the dialogue: scripted for tests and the demo, or typed."""
