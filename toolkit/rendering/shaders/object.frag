#version 330
// Object pass: Lambert diffuse + Blinn-Phong highlights from directional lights, computed in
// linear light; the surface colour is solid or a texture projected along the three object
// axes (triplanar mapping: no texture coordinates needed). Output is sRGB-encoded.
const int MAX_LIGHTS = 8;

uniform bool textured;
uniform sampler2D albedo_map;     // linear RGB, tiles seamlessly
uniform float repeats;            // texture repeats per object unit
uniform vec3 albedo;              // linear RGB, when not textured
uniform float ambient;
uniform int n_lights;
uniform vec3 light_direction[MAX_LIGHTS];  // view space, toward the light, unit
uniform vec3 light_color[MAX_LIGHTS];      // linear RGB times intensity
uniform float specular;
uniform float shininess;
uniform float mask_value;         // 1 for the object, 0 for distractors

in vec3 v_view_position;
in vec3 v_view_normal;
in vec3 v_object_position;
in vec3 v_object_normal;

layout(location = 0) out vec4 frag_color;
layout(location = 1) out float frag_mask;

vec3 encode_srgb(vec3 c) {
    c = clamp(c, 0.0, 1.0);
    return mix(12.92 * c, 1.055 * pow(c, vec3(1.0 / 2.4)) - 0.055, step(0.0031308, c));
}

vec3 surface() {
    if (!textured) return albedo;
    vec3 w = pow(abs(normalize(v_object_normal)), vec3(4.0));
    w /= (w.x + w.y + w.z);
    vec3 p = v_object_position * repeats;
    return texture(albedo_map, p.yz).rgb * w.x
         + texture(albedo_map, p.xz).rgb * w.y
         + texture(albedo_map, p.xy).rgb * w.z;
}

void main() {
    vec3 n = normalize(v_view_normal);
    if (!gl_FrontFacing) n = -n;
    vec3 to_eye = normalize(-v_view_position);
    vec3 base = surface();
    vec3 light = vec3(ambient);
    vec3 shine = vec3(0.0);
    for (int i = 0; i < n_lights; ++i) {
        float lambert = max(dot(n, light_direction[i]), 0.0);
        light += lambert * light_color[i];
        vec3 halfway = normalize(light_direction[i] + to_eye);
        float highlight = lambert > 0.0 ? pow(max(dot(n, halfway), 0.0), shininess) : 0.0;
        shine += specular * highlight * light_color[i];
    }
    frag_color = vec4(encode_srgb(base * light + shine), 1.0);
    frag_mask = mask_value;
}
