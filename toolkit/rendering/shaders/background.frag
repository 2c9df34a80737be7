#version 330
// Background pass: a solid colour, a texture tiled in image pixels, or an image scaled to
// cover the picture. Colours are linear; output is sRGB-encoded like the object's.
uniform int mode;               // 0 solid, 1 tiled texture, 2 covering image
uniform vec3 color;             // linear RGB
uniform sampler2D backdrop;     // linear RGB
uniform float tile;             // pixels per texture repeat (mode 1)
uniform vec2 viewport;          // image size, pixels
uniform vec2 cover;             // fraction of the image texture shown along x and y (mode 2)

layout(location = 0) out vec4 frag_color;
layout(location = 1) out float frag_mask;

vec3 encode_srgb(vec3 c) {
    c = clamp(c, 0.0, 1.0);
    return mix(12.92 * c, 1.055 * pow(c, vec3(1.0 / 2.4)) - 0.055, step(0.0031308, c));
}

void main() {
    vec3 c = color;
    if (mode == 1) {
        c = texture(backdrop, gl_FragCoord.xy / tile).rgb;
    } else if (mode == 2) {
        vec2 uv = gl_FragCoord.xy / viewport;
        c = texture(backdrop, 0.5 + (uv - 0.5) * cover).rgb;
    }
    frag_color = vec4(encode_srgb(c), 1.0);
    frag_mask = 0.0;
}
