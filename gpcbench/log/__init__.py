"""Run logging: the run.mcap message layout, writer, reader, Foxglove scene, run directories."""
