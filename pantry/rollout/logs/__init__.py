"""What a rollout writes as it runs: the MCAP episode log (rollout_log), its JSON messages and
schemas (messages), and Foxglove's scene per step (foxglove_scene, schemas/)."""
