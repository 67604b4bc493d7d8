// Injected before </body> of a Snakemake report by tests/test_workflow.py: walks every result
// category like a user (click the category, click each result's "eye" button) and records
// what the browser rendered, as JSON in a pre element with id report-probe.
window.addEventListener('load', async () => {
  const sleep = ms => new Promise(r => setTimeout(r, ms));
  const link = text => Array.from(document.querySelectorAll('a')).find(a => a.textContent.trim() === text);
  const found = {categories: [], results: {}, errors: []};
  try {
    await sleep(300);
    const home = Array.from(document.querySelectorAll('nav a')).map(a => a.textContent.trim());
    found.categories = home.filter(t => /^[0-9] /.test(t));
    for (const category of found.categories) {
      if (link('Results')) { link('Results').click(); await sleep(200); }
      link(category).click();
      await sleep(300);
      const rows = Array.from(document.querySelectorAll('nav tbody tr'));
      found.results[category] = [];
      for (let i = 0; i < rows.length; i++) {
        const row = Array.from(document.querySelectorAll('nav tbody tr'))[i];
        const name = row.querySelector('td').textContent.trim();
        row.querySelector('a[iconname="eye"]').click();
        await sleep(500);
        const images = Array.from(document.querySelectorAll('img'))
          .filter(img => img.src.startsWith('data:image/png'))
          .map(img => [img.naturalWidth, img.naturalHeight]);
        const frames = Array.from(document.querySelectorAll('iframe, embed, object')).length;
        const text = document.body.innerText.includes(name.split('/').pop()) ;
        found.results[category].push({name, images, frames, text});
      }
    }
  } catch (error) {
    found.errors.push(String(error));
  }
  const pre = document.createElement('pre');
  pre.id = 'report-probe';
  pre.textContent = JSON.stringify(found);
  document.body.appendChild(pre);
});
