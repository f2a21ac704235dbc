"""The robot cell: scene, plant, contact, control loop, removal in the loop, recordings, summaries."""

from __future__ import annotations

from models.lazy import lazy_exports

_EXPORTS = {
    "SceneConfig": "cell.scene",
    "CellScene": "cell.scene",
    "build_scene": "cell.scene",
    "CellPlant": "cell.plant",
    "PlantConfig": "cell.plant",
    "TangentPlane": "cell.contact",
    "TangentPlaneContact": "cell.contact",
    "CellLoop": "cell.loop",
    "LoopLog": "cell.loop",
    "joint_reference": "cell.loop",
    "sweep_reference": "cell.loop",
    "tool_pose_on_surface": "cell.loop",
    "RemovalInLoop": "cell.removal_hook",
    "Episode": "cell.episode",
    "EpisodeResult": "cell.episode",
    "EpisodeConfig": "cell.episode_config",
    "RegionSpec": "cell.episode_config",
    "load_episode_config": "cell.episode_config",
    "Recording": "cell.recording",
    "LoadedRecording": "cell.recording",
    "load_recording": "cell.recording",
    "zone_summary": "cell.summary",
    "format_summary": "cell.summary",
    "plot_deviations": "cell.summary",
    "plot_thickness_maps": "cell.maps",
    "surface_summary": "cell.surface_summary",
    "finish_recording": "cell.surface_summary",
    "write_summary_json": "cell.surface_summary",
}

__all__, __getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
