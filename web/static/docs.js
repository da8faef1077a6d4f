// Starts the vendored Swagger UI (web/static/swagger-ui, from npm) on /api/docs with this
// server's OpenAPI document. A separate file because the CSP allows no inline script.
"use strict";
window.addEventListener("DOMContentLoaded", () => {
  window.SwaggerUIBundle({
    url: "/api/openapi.json",
    dom_id: "#swagger-ui",
    deepLinking: false,
    // "Try it out" sends requests from this page; tokens go in "Authorize" (bearer).
    tryItOutEnabled: false,
    persistAuthorization: false,
  });
});
