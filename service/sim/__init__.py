"""The simulator: scenarios, a procedural aircraft, the renderer, GPS truth, a live source.

Entry points: `service.sim.output.simulate_to_dir` (what `runway-tracker simulate` runs),
`service.sim.live.SimulatedCamera` (a FrameSource for the station),
`service.sim.render.Renderer` (random-access frames with exact truth), and
`service.sim.encode.VideoWriter` (the video codecs of `simulate --codec`).
"""
