// The job service's HTTP API (docs/service.md), as used by the viewer. Every error the
// service sends is an RFC 9457 problem+json body; it is thrown as a ProblemError.

export class ProblemError extends Error {
  constructor(status, problem) {
    super(problem.detail || problem.title || `HTTP ${status}`);
    this.status = status;
    this.problem = problem;
  }
  get pointer() {
    return typeof this.problem.pointer === 'string' ? this.problem.pointer : null;
  }
}

async function request(method, path, body) {
  const init = { method, headers: { Accept: 'application/json' } };
  if (body !== undefined) {
    init.headers['Content-Type'] = 'application/json';
    init.body = JSON.stringify(body);
  }
  let response;
  try {
    response = await fetch(path, init);
  } catch (e) {
    throw new ProblemError(0, {
      title: 'The service cannot be reached',
      detail: `${method} ${path}: ${e.message}`,
    });
  }
  if (response.status === 204) return null;
  const text = await response.text();
  let doc = null;
  if (text) {
    try {
      doc = JSON.parse(text);
    } catch {
      doc = null;
    }
  }
  if (!response.ok) {
    const problem = doc && typeof doc === 'object' ? doc : { title: `HTTP ${response.status}`, detail: text };
    throw new ProblemError(response.status, problem);
  }
  return doc;
}

const jobPath = (id) => `/v1/jobs/${encodeURIComponent(id)}`;

export const api = {
  scenes: () => request('GET', '/v1/scenes'),
  jobs: (pageSize = 20) => request('GET', `/v1/jobs?page_size=${pageSize}`),
  status: (id) => request('GET', jobPath(id)),
  job: (id) => request('GET', `${jobPath(id)}/job`),
  result: (id) => request('GET', `${jobPath(id)}/result`),
  submit: (job) => request('POST', '/v1/jobs', job),
  validate: (job) => request('POST', '/v1/jobs:validate', job),
  cancel: (id) => request('POST', `${jobPath(id)}:cancel`),
  remove: (id) => request('DELETE', jobPath(id)),
  renderPng: (id) => `${jobPath(id)}/render.png`,
};
