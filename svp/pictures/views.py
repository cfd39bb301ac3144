"""``visitor_views.png`` / ``guide_views.png`` (paper Fig. 4 and 9): what each agent sees of
the pointed landmark from its initial and its planned position, rendered with pyrender, so a
person can check the planner's visibility scores by eye.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import trimesh
from matplotlib import colors as mcolors
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Polygon

from svp.bodies import Cylinders
from svp.models import VISIBILITY_UNIT_SR, PlanRequest, PlanResult
from svp.offscreen import camera_pose, focal_px, import_pyrender, render_scene, zfar_m
from svp.raycast import SceneRaycaster
from svp.render import SceneArrays, SegmentationRenderer
from svp.scenario import Scenario

#: Size of a perspective view (4:3, like a camera).
VIEW_WIDTH_PX = 640
VIEW_HEIGHT_PX = 480
#: Narrowest and widest vertical field of view of a perspective view.
MIN_YFOV_RAD = math.radians(50.0)
MAX_YFOV_RAD = math.radians(90.0)
#: The landmark's silhouette in a view.
OUTLINE_COLOUR = "#ffe600"
#: trimesh's colour for a mesh nobody coloured: such nodes get a colour by role instead.
TRIMESH_DEFAULT_RGBA = (102, 102, 102, 255)
FLOOR_RGBA = (0.80, 0.74, 0.62, 1.0)
WALL_RGBA = (0.86, 0.86, 0.84, 1.0)
LANDMARK_PALETTE = ("#e6550d", "#3182bd", "#31a354", "#756bb1", "#de2d26", "#fd8d3c", "#6baed6")


@dataclass(frozen=True, kw_only=True)
class Body:
    """Another agent as the planner models it (:mod:`svp.bodies`): a solid cylinder from the
    floor to ``head_clearance_m`` above its eyes, hiding what lies behind it."""

    x: float
    y: float
    radius_m: float
    eye_height_m: float
    head_clearance_m: float
    rgba: tuple[float, float, float, float]

    @property
    def height_m(self) -> float:
        """Top of the cylinder above the floor."""
        return self.eye_height_m + self.head_clearance_m

    def blocker(self, floor_z: float) -> Cylinders:
        """The planner's cylinder of this body (one row)."""
        return Cylinders.standing(
            xy=np.array([[self.x, self.y]]),
            radius_m=self.radius_m,
            floor_z=floor_z,
            eye_height_m=self.eye_height_m,
            head_clearance_m=self.head_clearance_m,
        )

    def mesh(self, floor_z: float, *, z0: float = 0.0, z1: float | None = None) -> trimesh.Trimesh:
        """The cylinder (or its slice between ``z0`` and ``z1`` above the floor) as triangles:
        64 sides, within 0.12 % of the true radius."""
        top = self.height_m if z1 is None else z1
        c = trimesh.creation.cylinder(radius=self.radius_m, height=top - z0, sections=64)
        c.apply_translation([self.x, self.y, floor_z + (z0 + top) / 2.0])
        return c


@dataclass(frozen=True, kw_only=True)
class View:
    """One perspective: where the eyes are and what the picture says about it."""

    title: str
    eye: np.ndarray  # float[3]
    bodies: tuple[Body, ...]
    #: the score the planner asks of these eyes (None: not said)
    threshold: float | None = None


def _uniform_colour(mesh: trimesh.Trimesh) -> tuple[float, float, float, float] | None:
    """The mesh's own colour when it has one (not trimesh's default grey), as RGBA in [0, 1]."""
    visual = mesh.visual
    rgba: np.ndarray | None = None
    if isinstance(visual, trimesh.visual.ColorVisuals):
        if visual.kind is None:
            return None
        rgba = np.asarray(visual.face_colors, dtype=float).mean(axis=0)
    else:
        material = getattr(visual, "material", None)
        factor = getattr(material, "baseColorFactor", None)
        if factor is None:
            main = getattr(material, "main_color", None)
            factor = main
        if factor is not None:
            rgba = np.asarray(factor, dtype=float)
    if rgba is None:
        return None
    if rgba.max() > 1.0:
        rgba = rgba / 255.0
    if np.allclose(rgba * 255.0, TRIMESH_DEFAULT_RGBA, atol=1.5):
        return None
    return (float(rgba[0]), float(rgba[1]), float(rgba[2]), 1.0)


def _role_colours(scenario: Scenario) -> dict[str, tuple[float, float, float, float]]:
    """A colour for each mesh node: its own, else floor / wall / a landmark palette colour."""
    # Scenario.mesh is the nodes concatenated in order: each node's first face tells its
    # landmarks; a node of several landmarks (a group and its members) takes the first's colour
    faces = scenario.face_landmarks
    owner: dict[str, int] = {}
    first_face = 0
    for node, mesh in scenario.node_meshes.items():
        group = int(faces.face_group[first_face]) if len(mesh.faces) else -1
        holders = np.flatnonzero(faces.groups[group]) if group >= 0 else np.zeros(0, int)
        if len(holders):
            owner[node] = int(holders[0])
        first_face += len(mesh.faces)
    out: dict[str, tuple[float, float, float, float]] = {}
    for node, mesh in scenario.node_meshes.items():
        own = _uniform_colour(mesh)
        if node not in owner and float(mesh.bounds[1, 2]) <= scenario.floor_z + 0.05:
            out[node] = FLOOR_RGBA  # always: a floor the colour of the walls hides the corners
        elif own is not None:
            out[node] = own
        elif node in owner:
            out[node] = mcolors.to_rgba(LANDMARK_PALETTE[owner[node] % len(LANDMARK_PALETTE)])
        else:
            out[node] = WALL_RGBA
    return out


class ViewRenderer:
    """Colour and segmentation renders of the scenario from given eyes (one GL context each).

    A colour render with lights shows the scene; a segmentation render of the same camera
    (:class:`svp.render.SegmentationRenderer`) gives the landmark's silhouette, outlined. The
    other agent stands in both renders as the planner models it, a cylinder from the floor to
    ``head_clearance_m`` above its eyes, so the outline loses what the body hides; the score
    under each view is the planner's measurement (rays, that cylinder stopping them:
    :func:`view_solid_angle_sr`).
    """

    def __init__(
        self, scenario: Scenario, *, width_px: int = VIEW_WIDTH_PX, height_px: int = VIEW_HEIGHT_PX
    ) -> None:
        self._pyrender = import_pyrender()
        self.scenario = scenario
        self.width_px = width_px
        self.height_px = height_px
        self._arrays = SceneArrays.from_scenario(scenario)
        self._static_meshes = self._merged_by_colour()
        self._seg: dict[float, SegmentationRenderer] = {}  # by field of view

    def _merged_by_colour(self) -> list[Any]:
        """One pyrender mesh per colour: per-node overhead dominates the render time."""
        pr = self._pyrender
        groups: dict[tuple[float, ...], list[trimesh.Trimesh]] = {}
        for node, rgba in _role_colours(self.scenario).items():
            groups.setdefault(tuple(round(c, 3) for c in rgba), []).append(
                self.scenario.node_meshes[node]
            )
        meshes = []
        for key, parts in groups.items():
            merged = trimesh.util.concatenate(
                [trimesh.Trimesh(p.vertices, p.faces, process=False) for p in parts]
            )
            material = pr.MetallicRoughnessMaterial(
                baseColorFactor=key, metallicFactor=0.0, roughnessFactor=0.9, doubleSided=True
            )
            meshes.append(pr.Mesh.from_trimesh(merged, material=material, smooth=False))
        return meshes

    def _body_mesh(self, body: Body) -> Any:
        """The body's cylinder in its colour, with a light band at its eyes (same outline)."""
        pr = self._pyrender
        floor = self.scenario.floor_z
        band = min(0.04, body.head_clearance_m, body.eye_height_m / 2.0)
        cuts = [0.0, body.eye_height_m - band, body.eye_height_m + band, body.height_m]
        light = tuple(0.55 + 0.45 * c for c in body.rgba[:3]) + (1.0,)
        primitives = []
        for k, (z0, z1) in enumerate(zip(cuts[:-1], cuts[1:], strict=True)):
            if z1 - z0 < 1e-6:
                continue
            material = pr.MetallicRoughnessMaterial(
                baseColorFactor=light if k == 1 else body.rgba,
                metallicFactor=0.0,
                roughnessFactor=0.7,
            )
            part = body.mesh(floor, z0=z0, z1=z1)
            primitives += pr.Mesh.from_trimesh(part, material=material, smooth=False).primitives
        return pr.Mesh(primitives=primitives)

    def fov_for(self, eye: np.ndarray, target_index: int) -> float:
        """A vertical field of view that holds the whole landmark, between 50° and 90°."""
        lm = self.scenario.landmarks[target_index]
        offsets = np.asarray(lm.mesh.vertices) - eye
        axis = lm.center - eye
        axis = axis / max(float(np.linalg.norm(axis)), 1e-9)
        cosines = offsets @ axis / np.maximum(np.linalg.norm(offsets, axis=1), 1e-9)
        half = float(np.arccos(np.clip(cosines.min(), -1.0, 1.0)))
        return float(np.clip(2.6 * half, MIN_YFOV_RAD, MAX_YFOV_RAD))

    def render(
        self, *, eye: np.ndarray, target_index: int, bodies: Sequence[Body]
    ) -> tuple[np.ndarray, np.ndarray, float]:
        """(rgb uint8[h, w, 3], landmark mask bool[h, w], yfov) looking at the landmark.

        The bodies stand in both renders: the mask is what of the landmark these eyes see
        with the other agent's cylinder hiding what lies behind it, as the planner counts it.
        """
        pr = self._pyrender
        lm = self.scenario.landmarks[target_index]
        yfov = round(self.fov_for(eye, target_index), 4)
        pose = camera_pose(eye, lm.center - eye, np.array([0.0, 0.0, 1.0]))
        scene = pr.Scene(bg_color=(0.78, 0.86, 0.95, 1.0), ambient_light=(0.45, 0.45, 0.45))
        for mesh in self._static_meshes:
            scene.add(mesh)
        for body in bodies:
            scene.add(self._body_mesh(body))
        camera = pr.PerspectiveCamera(
            yfov=yfov,
            aspectRatio=self.width_px / self.height_px,
            znear=0.05,
            zfar=zfar_m(np.asarray(self.scenario.mesh.vertices)),
        )
        scene.add(camera, pose=pose)
        # two soft sun lights and ambient: no light at the eyes, which would burn near walls
        for direction, intensity in (((-0.4, -0.6, -1.0), 1.6), ((0.6, 0.3, -0.5), 0.7)):
            d = np.asarray(direction) / np.linalg.norm(direction)
            light_pose = camera_pose(np.zeros(3), d, np.array([0.0, 0.0, 1.0]))
            scene.add(pr.DirectionalLight(color=np.ones(3), intensity=intensity), pose=light_pose)
        rgb = render_scene(
            scene,
            width_px=self.width_px,
            height_px=self.height_px,
            flags=pr.RenderFlags.SKIP_CULL_FACES,
        )
        seg = self._seg.get(yfov)
        if seg is None:
            seg = SegmentationRenderer(
                arrays=self._arrays,
                width_px=self.width_px,
                height_px=self.height_px,
                yfov_rad=yfov,
                znear_m=0.05,
            )
            self._seg[yfov] = seg
        mask = seg.render_landmark_mask(
            pose, target_index, occluders=[b.mesh(self.scenario.floor_z) for b in bodies]
        )
        return np.asarray(rgb), mask, yfov


def project_px(
    points: np.ndarray, pose: np.ndarray, *, yfov: float, width_px: int, height_px: int
) -> np.ndarray:
    """Pixel (col, row) of scenario points in a camera posed as ``pose``; NaN behind it."""
    world_to_cam = np.linalg.inv(pose)
    p = (world_to_cam[:3, :3] @ points.T).T + world_to_cam[:3, 3]
    f = focal_px(height_px, yfov)
    z = -p[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        col = width_px / 2.0 + f * p[:, 0] / z
        row = height_px / 2.0 - f * p[:, 1] / z
    out = np.column_stack([col, row])
    out[z <= 1e-6] = np.nan
    return out


def draw_view(
    ax: Axes,
    *,
    rgb: np.ndarray,
    mask: np.ndarray,
    title: str,
    landmark_name: str,
    hidden_box_px: np.ndarray | None,
) -> None:
    """The colour view with the landmark's silhouette outlined (or its hidden place marked)."""
    ax.imshow(rgb, interpolation="bilinear")
    h, w = mask.shape
    if mask.any():
        m = mask.astype(float)
        ax.contour(m, levels=[0.5], colors=["black"], linewidths=4.5)
        ax.contour(m, levels=[0.5], colors=[OUTLINE_COLOUR], linewidths=2.2)
        rows, cols = np.nonzero(mask)
        label_xy = (float(cols.mean()), float(rows.min()) - 8.0)
        label = landmark_name
    else:
        label = f"{landmark_name}: hidden"
        if hidden_box_px is not None and np.isfinite(hidden_box_px).all():
            (c0, r0), (c1, r1) = hidden_box_px.min(axis=0), hidden_box_px.max(axis=0)
            ax.add_patch(
                Polygon(
                    [(c0, r0), (c1, r0), (c1, r1), (c0, r1)],
                    closed=True,
                    fill=False,
                    edgecolor=OUTLINE_COLOUR,
                    lw=2.0,
                    ls="--",
                )
            )
            label_xy = (float(c0 + c1) / 2.0, float(r0) - 8.0)
        else:
            label_xy = (w / 2.0, h / 2.0)
    ax.text(
        float(np.clip(label_xy[0], 40, w - 40)),
        float(np.clip(label_xy[1], 14, h - 6)),
        label,
        color="black",
        fontsize=10,
        ha="center",
        va="bottom",
        fontweight="bold",
        bbox={"boxstyle": "round,pad=0.2", "facecolor": OUTLINE_COLOUR, "alpha": 0.9},
    )
    ax.set_xlim(0, w)
    ax.set_ylim(h, 0)
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_title(title, fontsize=10)


#: Rays of a view's score when the request does not say (PlannerParams.verification_rays).
VIEW_SCORE_RAYS = 1024


def view_solid_angle_sr(
    raycaster: SceneRaycaster, view: View, landmark_index: int, *, floor_z: float, rays: int
) -> float:
    """The landmark's visible solid angle (sr) from the view's eyes, as the planner measures
    it: the same rays, each body in the view a cylinder stopping them (one at most)."""
    if len(view.bodies) > 1:
        raise ValueError("a view's score counts one body at most")
    blockers = view.bodies[0].blocker(floor_z) if view.bodies else None
    eye = np.asarray(view.eye, dtype=float).reshape(1, 3)
    return float(
        raycaster.landmark_solid_angles(eye, landmark_index, rays=rays, blockers=blockers)[0]
    )


def _score_text(sr: float, view: View, body_name: str | None) -> str:
    text = f"visibility {sr / VISIBILITY_UNIT_SR:.2f} ({sr:.4f} sr)"
    if body_name is not None:
        text += f", {body_name}'s body as occluder"
    if view.threshold is not None:
        text += f"; needs ≥ {view.threshold:.2f}"
    return text


def write_views_picture(
    path: Path,
    *,
    views_renderer: ViewRenderer,
    raycaster: SceneRaycaster,
    views: Sequence[View],
    landmark_index: int,
    heading: str,
    body_name: str | None = None,
    rays: int = VIEW_SCORE_RAYS,
) -> Path:
    """One row of perspective views toward the landmark, side by side; each view's score is
    measured with ``rays`` rays, its body (``body_name``: whose) occluding."""
    name = views_renderer.scenario.landmarks[landmark_index].name
    fig = Figure(figsize=(6.4 * len(views), 5.6), dpi=100, layout="constrained")
    for k, view in enumerate(views):
        ax = fig.add_subplot(1, len(views), k + 1)
        rgb, mask, yfov = views_renderer.render(
            eye=view.eye, target_index=landmark_index, bodies=view.bodies
        )
        lm = views_renderer.scenario.landmarks[landmark_index]
        pose = camera_pose(view.eye, lm.center - view.eye, np.array([0.0, 0.0, 1.0]))
        box = project_px(
            np.asarray(trimesh.bounds.corners(lm.mesh.bounds)),
            pose,
            yfov=yfov,
            width_px=views_renderer.width_px,
            height_px=views_renderer.height_px,
        )
        sr = view_solid_angle_sr(
            raycaster,
            view,
            landmark_index,
            floor_z=views_renderer.scenario.floor_z,
            rays=rays,
        )
        title = f"{view.title}\n{_score_text(sr, view, body_name if view.bodies else None)}"
        draw_view(ax, rgb=rgb, mask=mask, title=title, landmark_name=name, hidden_box_px=box)
    fig.suptitle(heading, fontsize=12)
    fig.savefig(path, bbox_inches="tight")
    return path


def landmark_for_views(request: PlanRequest, result: PlanResult) -> str:
    """The landmark the views look at: the pointed one, else the request's first."""
    return result.landmark if result.landmark is not None else request.landmarks[0].name


def plan_views(
    scenario: Scenario, request: PlanRequest, result: PlanResult
) -> tuple[list[View], list[View]]:
    """The visitor's and the guide's views: initial and, with a solution, planned."""
    vm, gm = request.visitor_model, request.guide_model
    floor = scenario.floor_z
    clearance = request.params.head_clearance_m
    visitor_rgba = (0.10, 0.59, 0.25, 1.0)
    guide_rgba = (0.12, 0.37, 0.75, 1.0)
    visitor_needs = request.params.v_min_visitor / vm.acuity
    guide_needs = request.params.v_min_guide

    def guide_body(x: float, y: float) -> Body:
        return Body(
            x=x,
            y=y,
            radius_m=gm.body_radius_m,
            eye_height_m=gm.eye_height_m,
            head_clearance_m=clearance,
            rgba=guide_rgba,
        )

    def visitor_body(x: float, y: float) -> Body:
        return Body(
            x=x,
            y=y,
            radius_m=vm.body_radius_m,
            eye_height_m=vm.eye_height_m,
            head_clearance_m=clearance,
            rgba=visitor_rgba,
        )

    g0, v0 = request.guide, request.visitor
    visitor_views = [
        View(
            title=f"visitor, initial position ({v0.x:.1f}, {v0.y:.1f}), eyes {vm.eye_height_m:g} m",
            eye=np.array([v0.x, v0.y, floor + vm.eye_height_m]),
            bodies=(guide_body(g0.x, g0.y),),
            threshold=visitor_needs,
        )
    ]
    guide_views = [
        View(
            title=f"robot, initial position ({g0.x:.1f}, {g0.y:.1f}), eyes {gm.eye_height_m:g} m",
            eye=np.array([g0.x, g0.y, floor + gm.eye_height_m]),
            bodies=(visitor_body(v0.x, v0.y),),
            threshold=guide_needs,
        )
    ]
    if result.status == "ok" and result.guide is not None and result.visitor is not None:
        g, v = result.guide, result.visitor
        visitor_views.append(
            View(
                title=f"visitor, planned position ({v.x:.1f}, {v.y:.1f})",
                eye=np.array([v.x, v.y, floor + vm.eye_height_m]),
                bodies=(guide_body(g.x, g.y),),
                threshold=visitor_needs,
            )
        )
        guide_views.append(
            View(
                title=f"robot, planned position ({g.x:.1f}, {g.y:.1f})",
                eye=np.array([g.x, g.y, floor + gm.eye_height_m]),
                bodies=(visitor_body(v.x, v.y),),
                threshold=guide_needs,
            )
        )
    return visitor_views, guide_views
