// harvest-twin scene shader: soil heightfield, instanced spears and weed leaves, and
// the enclosure's interior. Every fragment writes linear radiance (sRGB-encoded by the
// target), and in the "full" variant also the camera-axis depth (f32 bits) and the
// instance id as u32 colour targets, which work on Vulkan and GL alike.

struct Light {
    pos_power: vec4<f32>,   // virtual point light (the wall patch an LED lights), power
    normal: vec4<f32>,      // emitting normal (into the enclosure)
};

struct Frame {
    view_proj: mat4x4<f32>,
    camera_from_world: mat4x4<f32>,
    world_from_rig: mat4x4<f32>,
    cam_pos: vec4<f32>,
    ambient: vec4<f32>,      // rgb ambient irradiance from multi-bounce, w = light count
    sun: vec4<f32>,          // direction to the sun (world), w = irradiance
    sky: vec4<f32>,          // rgb sky irradiance (cover-off), w = light colour-temperature tint
    light_rgb: vec4<f32>,    // LED colour
    camera: vec4<f32>,       // exposure*gain, vignetting strength, shot noise, read noise
    intrinsics: vec4<f32>,   // fx, fy, cx, cy (framebuffer convention)
    image: vec4<f32>,        // width, height, frame seed (as f32 bits), walls visible
    macro_map: vec4<f32>,    // origin x, origin y, 1/texel (1/m), layer width (texels)
    grain: vec4<f32>,        // unused, unused, albedo height (texels), last albedo layer
    lights: array<Light, 4>,
    shadow_region: vec4<f32>,  // ground shadow map: world x0, y0, 1/width (1/m), 1/height (1/m)
    shadow_misc: vec4<f32>,    // x: 1 when channel 0 holds the sun's shadow (cover off)
};

// One light's shadow pass: spears projected onto the ground plane from the light.
struct ShadowPass {
    light: vec4<f32>,          // point light position (w = 1) or direction to the sun (w = 0)
    region: vec4<f32>,         // as Frame.shadow_region
};

@group(0) @binding(0) var<uniform> frame: Frame;
@group(0) @binding(1) var macro_tex: texture_2d_array<f32>;
@group(0) @binding(3) var lin_clamp: sampler;
@group(0) @binding(5) var shadow_tex: texture_2d<f32>;
@group(0) @binding(7) var<uniform> shadow_pass: ShadowPass;

// Lighting is evaluated per vertex (the LED patches are a metre away, so irradiance
// varies slowly over a 40 mm soil cell or a spear's facet); the fragment only applies
// albedo, the ground shadow lookup, vignetting and noise. That is what makes the
// software rasteriser fast: a per-fragment light loop cost 60 % of the frame.
struct VsOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
    @location(1) amb: vec3<f32>,
    @location(2) albedo: vec3<f32>,
    @location(3) view_z: f32,
    @location(4) @interpolate(flat) id: u32,
    @location(5) s: f32,
    @location(6) direct: vec4<f32>,
};

struct LightTerms {
    amb: vec3<f32>,
    direct: vec4<f32>,
};

// Unshadowed light at p with normal n: ambient (+ sky, + LEDs in cover-off mode) and
// the four shadowable terms (the LEDs, or the sun in channel 0 when the cover is off).
fn light_terms(p: vec3<f32>, n: vec3<f32>) -> LightTerms {
    var t: LightTerms;
    t.amb = frame.ambient.rgb * (0.6 + 0.4 * n.z) + frame.sky.rgb * (0.5 + 0.5 * n.z);
    let count = u32(frame.ambient.w);
    var d = vec4<f32>(0.0);
    for (var i = 0u; i < count; i = i + 1u) {
        let l = frame.lights[i];
        let v = l.pos_power.xyz - p;
        let r2 = max(dot(v, v), 0.01);
        let dir = v * inverseSqrt(r2);
        // A wall patch emits like a Lambertian area: cosine at both ends, 1/r^2.
        d[i] = l.pos_power.w * max(dot(l.normal.xyz, -dir), 0.0) * max(dot(n, dir), 0.0) / r2;
    }
    let sun = frame.sun.w * max(dot(n, frame.sun.xyz), 0.0);
    if (frame.shadow_misc.x > 0.5) {
        t.amb = t.amb + frame.light_rgb.rgb * (d.x + d.y + d.z + d.w);
        t.direct = vec4<f32>(sun, 0.0, 0.0, 0.0);
    } else {
        t.amb = t.amb + vec3<f32>(sun);
        t.direct = d;
    }
    return t;
}

struct FsOut {
    @location(0) colour: vec4<f32>,
};

struct FsOutFull {
    @location(0) colour: vec4<f32>,
    @location(1) depth_bits: u32,
    @location(2) id: u32,
};

// Shadowed fraction of each light (channels: LEDs 0-3, or the sun in channel 0) at
// ground point p: one bilinear lookup in the coarse ground shadow map, whose texel
// size gives the soft edges of the large, diffuse LED patches.
fn ground_shadow(p: vec3<f32>) -> vec4<f32> {
    let uv = (p.xy - frame.shadow_region.xy) * frame.shadow_region.zw;
    if (any(uv < vec2<f32>(0.0)) || any(uv > vec2<f32>(1.0))) { return vec4<f32>(0.0); }
    return textureSampleLevel(shadow_tex, lin_clamp, uv, 0.0);
}

fn finish(v: VsOut, albedo: vec3<f32>, frag: vec4<f32>) -> vec4<f32> {
    return finish_s(v, albedo, frag, false);
}

fn finish_s(v: VsOut, albedo: vec3<f32>, frag: vec4<f32>, shadows: bool) -> vec4<f32> {
    var sh = vec4<f32>(0.0);
    if (shadows) { sh = ground_shadow(v.world); }
    let direct_rgb = mix(frame.light_rgb.rgb, vec3<f32>(1.0), frame.shadow_misc.x);
    let e = v.amb + direct_rgb * dot(v.direct, vec4<f32>(1.0) - sh);
    var c = albedo * e * frame.camera.x;
    // Vignetting: cos^4 fall-off scaled by its strength.
    let d = vec2<f32>((frag.x - frame.intrinsics.z) / frame.intrinsics.x, (frag.y - frame.intrinsics.w) / frame.intrinsics.y);
    let cos2 = 1.0 / (1.0 + dot(d, d));
    c = c * mix(1.0, cos2 * cos2, frame.camera.y);
    // Shot + read noise, seeded per frame and pixel (deterministic).
    if (frame.camera.z > 0.0 || frame.camera.w > 0.0) {
        let sigma = sqrt(max(c, vec3<f32>(0.0)) * frame.camera.z + vec3<f32>(frame.camera.w * frame.camera.w));
        c = c + sigma * gauss(vec2<u32>(frag.xy), bitcast<u32>(frame.image.z));
    }
    return vec4<f32>(clamp(c, vec3<f32>(0.0), vec3<f32>(1.0)), 1.0);
}

fn hash(x: u32) -> u32 {
    var h = x * 747796405u + 2891336453u;
    h = ((h >> ((h >> 28u) + 4u)) ^ h) * 277803737u;
    return (h >> 22u) ^ h;
}

fn gauss(px: vec2<u32>, seed: u32) -> vec3<f32> {
    // Two hashes give six 10-bit uniforms; the sum of two uniforms per channel is a
    // triangular variate, scaled to unit variance (sd of U1+U2-1 is 1/sqrt 6).
    let h0 = hash(px.x ^ hash(px.y ^ seed));
    let h1 = hash(h0);
    let a = vec3<f32>(f32(h0 & 1023u), f32((h0 >> 10u) & 1023u), f32((h0 >> 20u) & 1023u));
    let b = vec3<f32>(f32(h1 & 1023u), f32((h1 >> 10u) & 1023u), f32((h1 >> 20u) & 1023u));
    return ((a + b) / 1023.0 - vec3<f32>(1.0)) * 2.449;
}

fn project(world: vec3<f32>) -> vec4<f32> {
    return frame.view_proj * vec4<f32>(world, 1.0);
}

fn view_depth(world: vec3<f32>) -> f32 {
    return (frame.camera_from_world * vec4<f32>(world, 1.0)).z;
}

// ---------------------------------------------------------------- soil

@vertex
fn vs_soil(@location(0) pos: vec3<f32>, @location(1) normal: vec3<f32>) -> VsOut {
    var o: VsOut;
    o.clip = project(pos);
    o.world = pos;
    let lt = light_terms(pos, normal);
    o.amb = lt.amb;
    o.direct = lt.direct;
    o.albedo = vec3<f32>(0.0);
    o.view_z = view_depth(pos);
    o.id = 0u;
    o.s = 0.0;
    return o;
}

fn soil_albedo(w: vec3<f32>) -> vec3<f32> {
    let t = (w.xy - frame.macro_map.xy) * frame.macro_map.z;
    let layer_w = frame.macro_map.w;
    let layer = clamp(floor(t.x / layer_w), 0.0, frame.grain.w);
    let uv = vec2<f32>((t.x - layer * layer_w) / layer_w, t.y / frame.grain.z);
    // Macro albedo times grain, baked at the grain's 1 mm texels (one fetch, not two).
    let q = textureSampleLevel(macro_tex, lin_clamp, uv, i32(layer), 0.0).rgb;
    return q * q; // stored as sqrt(linear albedo)
}

@fragment
fn fs_soil(v: VsOut) -> FsOut {
    var o: FsOut;
    o.colour = finish_s(v, soil_albedo(v.world), v.clip, true);
    return o;
}

@fragment
fn fs_soil_full(v: VsOut) -> FsOutFull {
    var o: FsOutFull;
    o.colour = finish_s(v, soil_albedo(v.world), v.clip, true);
    o.depth_bits = bitcast<u32>(v.view_z);
    o.id = 0u;
    return o;
}

// ---------------------------------------------------------------- spears

struct SpearInst {
    @location(2) m0: vec4<f32>,
    @location(3) m1: vec4<f32>,
    @location(4) m2: vec4<f32>,
    @location(5) m3: vec4<f32>,
    @location(6) base_len: vec4<f32>,
    @location(7) axis_rad: vec4<f32>,
    @location(8) bend_taper: vec4<f32>,
    @location(9) colour_purple: vec4<f32>,
    @location(10) s_range: vec2<f32>,
    @location(11) id: u32,
};

const HEAD_FRACTION: f32 = 0.2;
const HEAD_BULGE: f32 = 0.25;
const PI: f32 = 3.14159265;

fn radius_profile(r0: f32, taper: f32, s: f32) -> f32 {
    let sc = clamp(s, 0.0, 1.0);
    let stem = r0 * (1.0 - (1.0 - taper) * sc);
    let u = max((sc - (1.0 - HEAD_FRACTION)) / HEAD_FRACTION, 0.0);
    let head = (1.0 + HEAD_BULGE * sin(PI * u)) * sqrt(max(1.0 - u * u * u * u, 0.0));
    return stem * head;
}

struct SpearGeo {
    world: vec3<f32>,
    normal: vec3<f32>,
    s: f32,
};

// Template vertex: x = s in [0, 1] along the spear (mapped into s_range; s < 0 rings
// reach below the base into the soil), y = angle around the stem (radians).
fn spear_geometry(tpl: vec2<f32>, inst: SpearInst) -> SpearGeo {
    let len = inst.base_len.w;
    let base = inst.base_len.xyz;
    let axis = inst.axis_rad.xyz;
    let bend = inst.bend_taper.xyz;
    var s = mix(inst.s_range.x, inst.s_range.y, clamp(tpl.x, 0.0, 1.0));
    if (tpl.x < 0.0) { s = inst.s_range.x - 0.03 / max(len, 0.01); }
    let d = len * s;
    let c = base + axis * d + bend * (0.5 * d * d);
    let t = normalize(axis + bend * d);
    var u = cross(t, vec3<f32>(0.0, 0.0, 1.0));
    if (dot(u, u) < 1e-6) { u = cross(t, vec3<f32>(1.0, 0.0, 0.0)); }
    u = normalize(u);
    let w = cross(t, u);
    let radial = u * cos(tpl.y) + w * sin(tpl.y);
    let r = radius_profile(inst.axis_rad.w, inst.bend_taper.w, s);
    let m = mat4x4<f32>(inst.m0, inst.m1, inst.m2, inst.m3);
    // Normal of the head leans towards the tip where the radius closes.
    let u_head = max((s - (1.0 - HEAD_FRACTION)) / HEAD_FRACTION, 0.0);
    let n = normalize(radial + t * (u_head * u_head * 1.5));
    var g: SpearGeo;
    g.world = (m * vec4<f32>(c + radial * r, 1.0)).xyz;
    g.normal = (m * vec4<f32>(n, 0.0)).xyz;
    g.s = s;
    return g;
}

@vertex
fn vs_spear(@location(0) tpl: vec2<f32>, inst: SpearInst) -> VsOut {
    let g = spear_geometry(tpl, inst);
    let s = g.s;
    var o: VsOut;
    o.clip = project(g.world);
    o.world = g.world;
    let lt = light_terms(g.world, normalize(g.normal));
    o.amb = lt.amb;
    o.direct = lt.direct;
    // Bract head darker, purple tint at tip and base.
    let headk = smoothstep(0.75, 0.9, s);
    let purple = inst.colour_purple.w * max(headk, 1.0 - smoothstep(0.0, 0.12, s));
    var col = inst.colour_purple.rgb * (1.0 - 0.35 * headk);
    col = mix(col, vec3<f32>(0.16, 0.05, 0.14), 0.7 * purple);
    o.albedo = col;
    o.view_z = view_depth(g.world);
    o.id = inst.id;
    o.s = s * inst.base_len.w;
    return o;
}

// Shadow pass: the spear projected from the light onto the plane z = 0, drawn into
// the ground shadow map (one channel per light, max-blended).
@vertex
fn vs_spear_shadow(@location(0) tpl: vec2<f32>, inst: SpearInst) -> @builtin(position) vec4<f32> {
    let p = spear_geometry(tpl, inst).world;
    let l = shadow_pass.light;
    var q: vec2<f32>;
    if (l.w > 0.5) {
        let k = l.z / max(l.z - p.z, 1e-3);
        q = l.xy + (p.xy - l.xy) * k;
    } else {
        q = p.xy - l.xy * (p.z / max(l.z, 1e-3));
    }
    let uv = (q - shadow_pass.region.xy) * shadow_pass.region.zw;
    return vec4<f32>(2.0 * uv.x - 1.0, 1.0 - 2.0 * uv.y, 0.5, 1.0);
}

@fragment
fn fs_shadow() -> @location(0) vec4<f32> {
    return vec4<f32>(0.85);
}

fn spear_albedo(v: VsOut) -> vec3<f32> {
    // Faint longitudinal streaks and bract scales near the head.
    let streak = 1.0 + 0.06 * sin(v.s * 900.0);
    return v.albedo * streak;
}

@fragment
fn fs_spear(v: VsOut) -> FsOut {
    var o: FsOut;
    o.colour = finish(v, spear_albedo(v), v.clip);
    return o;
}

@fragment
fn fs_spear_full(v: VsOut) -> FsOutFull {
    var o: FsOutFull;
    o.colour = finish(v, spear_albedo(v), v.clip);
    o.depth_bits = bitcast<u32>(v.view_z);
    o.id = v.id;
    return o;
}

// ---------------------------------------------------------------- weed leaves

struct LeafInst {
    @location(2) centre_az: vec4<f32>,      // centre xyz, azimuth
    @location(3) shape: vec4<f32>,          // lift, length, width, unused
    @location(4) colour: vec4<f32>,
    @location(5) id: u32,
};

// Template: x in [0, 1] along the leaf, y in [-1, 1] across it.
@vertex
fn vs_leaf(@location(0) tpl: vec2<f32>, inst: LeafInst) -> VsOut {
    let az = inst.centre_az.w;
    let lift = inst.shape.x;
    let dir = vec3<f32>(cos(az) * cos(lift), sin(az) * cos(lift), sin(lift));
    let side = vec3<f32>(-sin(az), cos(az), 0.0);
    let half_w = 0.5 * inst.shape.z * sin(PI * tpl.x);
    // Leaves droop back towards the soil at their ends.
    let droop = vec3<f32>(0.0, 0.0, -0.6 * inst.shape.y * sin(lift) * tpl.x * tpl.x);
    let world = inst.centre_az.xyz + vec3<f32>(0.0, 0.0, 0.002) + dir * (tpl.x * inst.shape.y) + droop + side * (tpl.y * half_w);
    var o: VsOut;
    o.clip = project(world);
    o.world = world;
    let lt = light_terms(world, normalize(cross(dir, side) + vec3<f32>(0.0, 0.0, 0.3)));
    o.amb = lt.amb;
    o.direct = lt.direct;
    o.albedo = inst.colour.rgb * (0.85 + 0.3 * abs(tpl.y));
    o.view_z = view_depth(world);
    o.id = inst.id;
    o.s = tpl.x;
    return o;
}

@fragment
fn fs_leaf(v: VsOut) -> FsOut {
    var o: FsOut;
    o.colour = finish(v, v.albedo, v.clip);
    return o;
}

@fragment
fn fs_leaf_full(v: VsOut) -> FsOutFull {
    var o: FsOutFull;
    o.colour = finish(v, v.albedo, v.clip);
    o.depth_bits = bitcast<u32>(v.view_z);
    o.id = v.id;
    return o;
}

// ---------------------------------------------------------------- enclosure interior

@vertex
fn vs_wall(@location(0) pos: vec3<f32>, @location(1) normal: vec3<f32>) -> VsOut {
    let world = (frame.world_from_rig * vec4<f32>(pos, 1.0)).xyz;
    var o: VsOut;
    o.clip = project(world);
    o.world = world;
    let lt = light_terms(world, (frame.world_from_rig * vec4<f32>(normal, 0.0)).xyz);
    o.amb = lt.amb;
    o.direct = lt.direct;
    o.albedo = vec3<f32>(0.05, 0.05, 0.055);
    o.view_z = view_depth(world);
    o.id = 0u;
    o.s = 0.0;
    return o;
}

@fragment
fn fs_wall(v: VsOut) -> FsOut {
    var o: FsOut;
    o.colour = finish(v, v.albedo, v.clip);
    return o;
}

@fragment
fn fs_wall_full(v: VsOut) -> FsOutFull {
    var o: FsOutFull;
    o.colour = finish(v, v.albedo, v.clip);
    o.depth_bits = bitcast<u32>(v.view_z);
    o.id = 0u;
    return o;
}
