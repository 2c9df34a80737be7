#version 330
// Object pass: positions and normals in the object's own (normalised) frame.
uniform mat4 mvp;          // object -> clip
uniform mat4 model_view;   // object -> view
uniform mat3 normal_view;  // object normals -> view normals

in vec3 in_position;
in vec3 in_normal;

out vec3 v_view_position;
out vec3 v_view_normal;
out vec3 v_object_position;
out vec3 v_object_normal;

void main() {
    gl_Position = mvp * vec4(in_position, 1.0);
    v_view_position = (model_view * vec4(in_position, 1.0)).xyz;
    v_view_normal = normal_view * in_normal;
    v_object_position = in_position;
    v_object_normal = in_normal;
}
