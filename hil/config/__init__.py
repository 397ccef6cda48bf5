"""What a run is told: missions and devices files read as strict TOML, and the bundled missions."""
